"""Discrete → continuous affine models: exact recovery from ZOH, and the GP against the true field."""

from __future__ import annotations

import zlib

import numpy as np
import pytest
import scipy.linalg

from conftest import analytic_jacobian, pendulum

from pipeline.affine import continuous_from_discrete, discrete_affine


def zoh(A_c: np.ndarray, B_c: np.ndarray, C_c: np.ndarray, T: float):
    """Exact sample-and-hold discretisation of ẋ = A_c x + B_c u + C_c over T.

    exp([[A_c, B_c, C_c], [0, 0, 0]] T) = [[A, B, C], [0, I, 0], [0, 0, 1]] with the constant
    input and the constant 1 as extra held states.
    """
    nx, nu = B_c.shape
    M = np.zeros((nx + nu + 1, nx + nu + 1))
    M[:nx, :nx], M[:nx, nx:nx + nu], M[:nx, -1] = A_c, B_c, C_c
    E = scipy.linalg.expm(M * T)
    return E[:nx, :nx], E[:nx, nx:nx + nu], E[:nx, -1]


def _system(rng, nx, nu, kind):
    if kind == "stable":
        Q = rng.standard_normal((nx, nx))
        A_c = -(Q @ Q.T) / nx - 0.5 * np.eye(nx) + 0.5 * (Q - Q.T)
    elif kind == "unstable":
        A_c = rng.standard_normal((nx, nx)) + 1.0 * np.eye(nx)
    elif kind == "double_integrator":  # singular A_c (nilpotent): Φ⁻¹ is not A_c⁻¹-based
        A_c = np.zeros((nx, nx))
        A_c[np.arange(nx - 1), np.arange(1, nx)] = 1.0
    elif kind == "zero":
        A_c = np.zeros((nx, nx))
    else:
        raise ValueError(kind)
    return A_c, rng.standard_normal((nx, nu)), rng.standard_normal(nx)


@pytest.mark.parametrize("kind", ["stable", "unstable", "double_integrator", "zero"])
@pytest.mark.parametrize(("nx", "nu", "T"), [(2, 1, 0.01), (3, 2, 0.05), (4, 1, 0.1)])
def test_continuous_from_discrete_recovers_zoh(kind, nx, nu, T):
    rng = np.random.default_rng([zlib.crc32(kind.encode()), nx, nu])
    systems = [_system(rng, nx, nu, kind) for _ in range(3)]
    A, B, C = (np.array(parts) for parts in zip(*(zoh(*s, T) for s in systems)))
    if kind == "unstable":
        assert max(np.linalg.eigvals(a).real.max() for a, _, _ in systems) > 0.1
    A_c, B_c, C_c = continuous_from_discrete(A, B, C, T)
    # measured max error over all cases: 3.7e-14 (logm/expm round-off)
    for i, (a, b, c) in enumerate(systems):
        scale = max(1.0, np.abs(a).max())
        np.testing.assert_allclose(A_c[i], a, rtol=0, atol=1e-9 * scale)
        np.testing.assert_allclose(B_c[i], b, rtol=0, atol=1e-9 * max(1.0, np.abs(b).max()))
        np.testing.assert_allclose(C_c[i], c, rtol=0, atol=1e-9 * max(1.0, np.abs(c).max()))


def test_pendulum_double_integrator_case():
    """A_c = [[0, 1], [0, 0]] exactly (singular), B_c = [0, 16], C_c = [0, 2]: closed-form ZOH."""
    T = 0.05
    A = np.array([[[1.0, T], [0.0, 1.0]]])
    B = np.array([[[16 * T**2 / 2], [16 * T]]])
    C = np.array([[2 * T**2 / 2, 2 * T]])
    A_c, B_c, C_c = continuous_from_discrete(A, B, C, T)
    np.testing.assert_allclose(A_c[0], [[0.0, 1.0], [0.0, 0.0]], rtol=0, atol=1e-12)
    np.testing.assert_allclose(B_c[0], [[0.0], [16.0]], rtol=0, atol=1e-10)
    np.testing.assert_allclose(C_c[0], [0.0, 2.0], rtol=0, atol=1e-10)


def test_continuous_from_discrete_rejects_negative_eigenvalues():
    A = np.array([[[-0.5, 0.0], [0.0, 0.9]]])
    with pytest.raises(ValueError, match="not real"):
        continuous_from_discrete(A, np.zeros((1, 2, 1)), np.zeros((1, 2)), 0.01)


def test_discrete_affine_formula():
    rng = np.random.default_rng(3)
    x, u = rng.standard_normal((4, 3)), rng.standard_normal((4, 2))
    h = rng.standard_normal((4, 3))
    jx, ju = rng.standard_normal((4, 3, 3)), rng.standard_normal((4, 3, 2))
    A, B, C = discrete_affine(x, u, h, jx, ju)
    np.testing.assert_array_equal(A, np.eye(3) + jx)
    np.testing.assert_array_equal(B, ju)
    # the affine model reproduces x + h at the linearisation point and is linear around it
    np.testing.assert_allclose(np.einsum("nij,nj->ni", A, x) + np.einsum("nij,nj->ni", B, u) + C, x + h,
                               atol=1e-13)
    dx, du = rng.standard_normal((4, 3)), rng.standard_normal((4, 2))
    np.testing.assert_allclose(np.einsum("nij,nj->ni", A, x + dx) + np.einsum("nij,nj->ni", B, u + du) + C,
                               x + h + np.einsum("nij,nj->ni", A, dx) + np.einsum("nij,nj->ni", B, du),
                               atol=1e-12)


def test_exact_rk4_model_gives_the_true_field():
    """Exact discrete model (autograd through RK4) → continuous: A_c ≈ ∂f/∂x at the hold midpoint."""
    system = pendulum()
    rng = np.random.default_rng(4)
    x = rng.uniform([-3.0, -4.0], [3.0, 4.0], (10, 2))
    u = rng.uniform(-0.6, 0.6, (10, 1))
    A, B, C = system.discrete_affine(x, u, 0.01, 20)
    A_c, B_c, C_c = continuous_from_discrete(A, B, C, 0.01)
    mid = x + 0.005 * system.f_numpy(x, u)
    np.testing.assert_allclose(A_c, analytic_jacobian(mid), rtol=0, atol=0.03)
    np.testing.assert_allclose(B_c[:, 1, 0], 16.0, rtol=1e-3)
    np.testing.assert_allclose(B_c[:, 0, 0], 0.0, atol=1e-2)


# --- the well-fitted GP -----------------------------------------------------------------------
# Why not exactly ∂f/∂x(x̄): A_c = log(∂F_T/∂x)/T is the Jacobian *averaged along the 0.01 s
# hold*, so with θ̇ ≠ 0 it is (g/l) cos θ at θ ≈ θ̄ + θ̇ T/2, not at θ̄ (≈ 0.36 off at |θ̇| = 4).
# Measured (seed 0, 60 transitions, 3 restarts):
#   θ̇ = 0, seven θ: max |A_c − J(x̄)| = 6.4e-3 (≈ 3e-4 of g/l = 19.62); tolerance 0.03;
#   random (θ, θ̇): max |A_c − J(x̄ + T/2 f)| = 6.3e-3; tolerance 0.03;
#   max |A_c(GP) − A_c(exact RK4 model)| = 1.8e-4; tolerance 1e-3;
#   θ̇ = 0: max |A_c x + C_c − f(x)| = 9.1e-5; random states: 2.4e-3 (field up to ~20); tolerances
#   1e-3 and 1e-2.
THETAS = np.array([-2.5, -1.2, -0.4, 0.0, 0.7, 1.6, 2.8])


def _gp_continuous(pendulum_gp, x):
    u = np.zeros((len(x), 1))
    A, B, C = pendulum_gp.dynamics.affine(x, u)
    return continuous_from_discrete(A, B, C, pendulum_gp.period)


def test_gp_continuous_jacobian_matches_analytic_at_rest(pendulum_gp):
    x = np.column_stack([THETAS, np.zeros_like(THETAS)])
    A_c, B_c, C_c = _gp_continuous(pendulum_gp, x)
    np.testing.assert_allclose(A_c, analytic_jacobian(x), rtol=0, atol=0.03)
    xdot = np.einsum("nij,nj->ni", A_c, x) + C_c
    np.testing.assert_allclose(xdot, pendulum().f_numpy(x, np.zeros((len(x), 1))), rtol=0, atol=1e-3)
    np.testing.assert_array_equal(B_c, 0.0)  # u is not a GP input of the phase model


def test_gp_continuous_jacobian_matches_analytic_moving(pendulum_gp):
    rng = np.random.default_rng(5)
    x = rng.uniform([-3.0, -4.0], [3.0, 4.0], (20, 2))
    u = np.zeros((20, 1))
    A_c, _, C_c = _gp_continuous(pendulum_gp, x)
    system = pendulum()
    np.testing.assert_allclose(A_c, analytic_jacobian(x + 0.005 * system.f_numpy(x, u)), rtol=0, atol=0.03)
    A, B, C = system.discrete_affine(x, u, pendulum_gp.period, 20)
    A_c_exact, _, _ = continuous_from_discrete(A, B, C, pendulum_gp.period)
    np.testing.assert_allclose(A_c, A_c_exact, rtol=0, atol=1e-3)
    xdot = np.einsum("nij,nj->ni", A_c, x) + C_c
    np.testing.assert_allclose(xdot, system.f_numpy(x, u), rtol=0, atol=1e-2)


def _by_logm(A, B, C, T):
    """The one-matrix-at-a-time reference (scipy's logm and the block exponential)."""
    from pipeline.affine import _one_by_logm

    parts = [_one_by_logm(A[i], B[i], C[i], T, i) for i in range(len(A))]
    return tuple(np.array(p) for p in zip(*parts))


def test_the_batched_eigen_path_equals_logm_one_by_one():
    """Random near-identity A (a step of a smooth flow), a pendulum-like band where A is nearly
    defective (the eigen path hands those to logm), complex pairs: every row within 1e-9 of logm."""
    rng = np.random.default_rng(7)
    T = 0.01
    jac = rng.standard_normal((400, 3, 3)) * 3.0
    jac[:50, :2, :2] = [[0.0, 1.0], [1e-9, 0.0]]  # nearly a double integrator: defective
    A = np.array([scipy.linalg.expm(j * T) for j in jac])
    B, C = rng.standard_normal((400, 3, 2)), rng.standard_normal((400, 3))
    got, ref = continuous_from_discrete(A, B, C, T), _by_logm(A, B, C, T)
    for g, r in zip(got, ref):
        scale = np.maximum(1.0, np.abs(r).max(axis=tuple(range(1, r.ndim)), keepdims=True))
        assert np.abs((g - r) / scale).max() < 1e-9
    assert np.iscomplexobj(np.linalg.eigvals(A[60:])) and not np.isreal(np.linalg.eigvals(A[60:])).all()
