"""The analytic pendulum: f, its Jacobians and its RK4 sample-and-hold linearisation."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from conftest import G_OVER_L, INV_ML2, PARAMS, analytic_jacobian, central_jacobian, pendulum

from pipeline.errors import ConfigError
from pipeline.systems import make_system, wrap_angle


def test_constants():
    assert G_OVER_L == pytest.approx(19.62, abs=1e-12)
    assert INV_ML2 == pytest.approx(16.0, abs=1e-12)


def test_f_matches_closed_form():
    rng = np.random.default_rng(1)
    x = rng.uniform([-4.0, -6.0], [4.0, 6.0], (50, 2))
    u = rng.uniform(-1.0, 1.0, (50, 1))
    xdot = pendulum().f_numpy(x, u)
    np.testing.assert_allclose(xdot[:, 0], x[:, 1], rtol=0, atol=0)
    np.testing.assert_allclose(xdot[:, 1], 19.62 * np.sin(x[:, 0]) + 16.0 * u[:, 0], rtol=1e-14, atol=1e-13)


def test_f_batched_over_leading_dims():
    system = pendulum()
    x = torch.randn(3, 4, 2, dtype=torch.float64)
    u = torch.randn(3, 4, 1, dtype=torch.float64)
    out = system.f(x, u)
    assert out.shape == (3, 4, 2)
    torch.testing.assert_close(out[1, 2], system.f(x[1, 2], u[1, 2]), rtol=0, atol=0)


def test_upright_is_an_unstable_equilibrium():
    xdot = pendulum().f_numpy(np.array([[0.0, 0.0], [np.pi, 0.0]]), np.zeros((2, 1)))
    np.testing.assert_allclose(xdot, 0.0, atol=1e-14)


def test_continuous_jacobians_upright():
    A, B = pendulum().continuous_jacobians(np.zeros((1, 2)), np.zeros((1, 1)))
    np.testing.assert_allclose(A[0], [[0.0, 1.0], [19.62, 0.0]], rtol=1e-14, atol=0)
    np.testing.assert_allclose(B[0], [[0.0], [16.0]], rtol=1e-14, atol=0)
    eig = np.sort(np.linalg.eigvals(A[0]).real)
    np.testing.assert_allclose(eig, [-math.sqrt(19.62), math.sqrt(19.62)], rtol=1e-12)
    np.testing.assert_allclose(eig, [-4.4294, 4.4294], atol=1e-4)


def test_continuous_jacobians_at_random_states():
    rng = np.random.default_rng(2)
    x = rng.uniform([-np.pi, -5.0], [np.pi, 5.0], (20, 2))
    u = rng.uniform(-0.6, 0.6, (20, 1))
    A, B = pendulum().continuous_jacobians(x, u)
    np.testing.assert_allclose(A, analytic_jacobian(x), rtol=1e-13, atol=1e-13)
    np.testing.assert_allclose(B, np.broadcast_to([[0.0], [16.0]], B.shape), rtol=0, atol=0)


@pytest.mark.parametrize("period", [0.01, 0.05])
def test_discrete_affine_against_finite_differences(period):
    """A, B (complex step through RK4) equal central differences of step_numpy; C closes the model."""
    system = pendulum()
    rng = np.random.default_rng(3)
    x = rng.uniform([-np.pi, -5.0], [np.pi, 5.0], (6, 2))
    u = rng.uniform(-0.6, 0.6, (6, 1))
    A, B, C = system.discrete_affine(x, u, period, substeps=20)
    eps = 1e-6
    A_fd = central_jacobian(lambda xx: system.step_numpy(xx, u, period, 20), x, eps)
    B_fd = central_jacobian(lambda uu: system.step_numpy(x, uu, period, 20), u, eps)
    # central differences: O(eps²)·|F'''| truncation + O(1e-16/eps) rounding ≈ 1e-9 here
    np.testing.assert_allclose(A, A_fd, rtol=0, atol=1e-8)
    np.testing.assert_allclose(B, B_fd, rtol=0, atol=1e-8)
    x_next = system.step_numpy(x, u, period, 20)
    np.testing.assert_allclose(np.einsum("nij,nj->ni", A, x) + np.einsum("nij,nj->ni", B, u) + C,
                               x_next, rtol=0, atol=1e-12)
    # to first order in T: ∂θ̇⁺/∂u ≈ 16 T (the correction is O((g/l) T²) ≲ 5 %)
    np.testing.assert_allclose(B[:, 1, 0], 16.0 * period, rtol=0.1)


def test_step_converges_to_exact_small_angle_solution():
    """Linearised upright dynamics from (θ0, 0), u = 0: θ(t) = θ0 cosh(ωt); tiny θ0 keeps sin θ ≈ θ."""
    theta0, t = 1e-6, 0.3
    omega = math.sqrt(19.62)
    x = pendulum().step_numpy(np.array([theta0, 0.0]), np.array([0.0]), t, 300)
    np.testing.assert_allclose(x, [theta0 * math.cosh(omega * t), theta0 * omega * math.sinh(omega * t)],
                               rtol=1e-9)


def test_wrap_angle():
    np.testing.assert_allclose(wrap_angle(np.array([0.0, np.pi, -np.pi, 3 * np.pi / 2, 7.0, -7.0])),
                               [0.0, -np.pi, -np.pi, -np.pi / 2, 7.0 - 2 * np.pi, -7.0 + 2 * np.pi],
                               atol=1e-15)


def test_make_system():
    assert make_system("pipeline.systems.pendulum.Pendulum", PARAMS).gravity == 9.81
    assert make_system("pipeline.systems.pendulum:Pendulum", PARAMS).gravity == 9.81
    with pytest.raises(ConfigError, match="has no 'Nosuch'"):
        make_system("pipeline.systems.pendulum.Nosuch", PARAMS)
    with pytest.raises(ConfigError, match="cannot import module 'nosuch'"):
        make_system("nosuch.Pendulum", PARAMS)
    with pytest.raises(ConfigError, match="not an import path"):
        make_system("pendulum", PARAMS)
    with pytest.raises(ConfigError, match="bad parameters"):
        make_system("pipeline.systems.pendulum.Pendulum", {"mass": 1.0, "length": 1.0})



def _system_configs() -> list[str]:
    from conftest import CONF_DIR

    return sorted(p.stem for p in (CONF_DIR / "system").glob("*.yaml"))


@pytest.mark.parametrize("name", _system_configs())
def test_complex_step_equals_reverse_mode(name, monkeypatch):
    """Every shipped system's analytic model declares f holomorphic: its complex-step (A, B, C)
    equal reverse-mode autograd through the same RK4 to rounding (measured on the segway: 9e-16
    in A at 41 points), on states far from the equilibria and with large inputs."""
    from omegaconf import OmegaConf

    from conftest import compose_config

    with compose_config([f"system={name}"]) as cfg:
        if cfg.system.model is None:
            pytest.skip(f"system '{name}' has no analytic model")
        system = make_system(cfg.system.model, OmegaConf.to_container(cfg.system.params, resolve=True))
    assert system.holomorphic
    rng = np.random.default_rng(7)
    x = rng.normal(0.0, 1.0, (12, system.nx))
    u = rng.normal(0.0, 2.0, (12, system.nu))
    fast = system.discrete_affine(x, u, 0.05, 5)
    monkeypatch.setattr(system, "holomorphic", False)
    reverse = system.discrete_affine(x, u, 0.05, 5)
    for a, b, label in zip(fast, reverse, "ABC"):
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-13 * max(1.0, np.abs(b).max()), err_msg=label)


@pytest.mark.parametrize("name", _system_configs())
def test_inert_states_are_not_read_and_keep_the_jacobian(name, monkeypatch):
    """A state declared inert is one f does not read: ẋ is unchanged when it moves, and the complex
    step that skips its direction gives the (A, B, C) of the one that spends a direction on every
    coordinate, bit for bit."""
    from omegaconf import OmegaConf

    from conftest import compose_config

    with compose_config([f"system={name}"]) as cfg:
        if cfg.system.model is None:
            pytest.skip(f"system '{name}' has no analytic model")
        system = make_system(cfg.system.model, OmegaConf.to_container(cfg.system.params, resolve=True))
    if not system.inert_states:
        pytest.skip(f"system '{name}' declares no inert states")
    inert = [system.state_names.index(s) for s in system.inert_states]
    rng = np.random.default_rng(3)
    x = rng.normal(0.0, 1.0, (9, system.nx))
    u = rng.normal(0.0, 2.0, (9, system.nu))
    x[:3], u[:2] = 0.0, 0.0  # at rest: exact zeros, where a real part could pick up O(h²) terms
    x[3, 1:] = 0.0
    moved = x.copy()
    moved[:, inert] += rng.normal(0.0, 5.0, (9, len(inert)))
    np.testing.assert_array_equal(system.f_numpy(moved, u), system.f_numpy(x, u))
    skipping = system.discrete_affine(x, u, 0.05, 5)
    monkeypatch.setattr(system, "inert_states", ())
    full = system.discrete_affine(x, u, 0.05, 5)
    for a, b, label in zip(skipping, full, "ABC"):
        np.testing.assert_array_equal(a, b, err_msg=label)
