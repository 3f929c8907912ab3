"""The least-squares prior mean (``mean="least_squares"``, pipeline/gp/fit.py and
pipeline/gp/least_squares_mean.py): the affine baseline's line (ridge least squares on s; a
wrapped angle by its first harmonic) held fixed, the kernel fitted on its residuals."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
import torch

from conftest import central_jacobian, compose_config, fit_settings, periodic_targets
from pipeline import config as schema
from pipeline.errors import ConfigError
from pipeline.gp.fast import FastMeanJacobian
from pipeline.gp.fit import fit_gps
from pipeline.gp.kernel import affine_mean
from pipeline.gp.least_squares_mean import wrapped_dims
from pipeline.gp.posterior import GPPosterior
from pipeline.linear_model import fit_affine

PERIODIC, RBF = [0], [1, 2]
RIDGE = 1e-6


def _fit(s, y, **kw):
    """The least-squares-mean fit, its noise floor 1e-4 (K's condition ~1e4: the posteriors below
    can be compared tightly)."""
    settings = fit_settings(restarts=2, max_iter=100, mean="least_squares", affine_ridge=RIDGE, noise_floor=1e-4, **kw)
    return fit_gps(s, y, PERIODIC, RBF, settings)


def _narrow(s):
    """The same points with θ on a small arc (a third of its [−π, π] range becomes ±0.3 rad)."""
    return np.column_stack([0.3 * s[:, 0] / np.pi, s[:, 1:]])


def _lstsq_line(s, y):
    """numpy's least squares (no ridge) of y on [θ or (sin θ, cos θ), v, w, 1], the harmonic
    where θ's training range exceeds π: the coefficients as (W (n_out, 3), sin (n_out, 1), cos, b)."""
    wrapped = np.ptp(s[:, 0]) > np.pi
    angle = [np.sin(s[:, 0]), np.cos(s[:, 0])] if wrapped else [s[:, 0]]
    coef = np.linalg.lstsq(np.column_stack(angle + [s[:, 1], s[:, 2], np.ones(len(s))]), y, rcond=None)[0].T
    zero = np.zeros((y.shape[1], 1))
    if wrapped:
        return np.column_stack([zero, coef[:, 2:4]]), coef[:, :1], coef[:, 1:2], coef[:, 4]
    return coef[:, :3], zero, zero, coef[:, 3]


def _line(hypers):
    """The fitted prior mean h(q), from the record's mean alone (pipeline.gp.kernel.affine_mean)."""
    return lambda q: affine_mean(hypers, torch.as_tensor(np.atleast_2d(q))).numpy()


def test_wrapped_angles_are_those_whose_training_range_exceeds_half_a_period():
    s = np.array([[-1.6, 0.0, 10.0], [1.6, 1.0, -10.0]])  # θ spans 3.2 > π; the RBF column is never an angle
    assert wrapped_dims(s, [0], 2 * np.pi) == [0]
    assert wrapped_dims(s * [0.98, 1, 1], [0], 2 * np.pi) == []  # 3.136 < π
    assert wrapped_dims(s, [0], 8.0) == []  # half of period 8 is 4
    assert wrapped_dims(s, [0, 2], 2 * np.pi) == [0, 2] and wrapped_dims(s, [], 2 * np.pi) == []


@pytest.mark.parametrize("wrap", [True, False], ids=["theta_wraps", "theta_on_an_arc"])
def test_the_mean_is_the_least_squares_line_and_the_kernel_the_constant_fit_of_its_residuals(monkeypatch, wrap):
    """The line: numpy's least squares in the harmonic of a wrapped θ, in θ itself on an arc
    (then exactly the affine baseline's fit_affine line); the kernel: the constant-mean fit, with
    the same settings, of the targets minus that line."""
    from pipeline.gp import fit as fit_module

    s, y = periodic_targets(25, 4)
    s = s if wrap else _narrow(s)
    calls = []
    real = fit_module.fit_gps

    def spy(inputs, targets, periodic_dims, rbf_dims, settings):
        result = real(inputs, targets, periodic_dims, rbf_dims, settings)
        calls.append((np.array(targets), settings, result))
        return result

    monkeypatch.setattr(fit_module, "fit_gps", spy)
    settings = fit_settings(restarts=2, max_iter=100, mean="least_squares", affine_ridge=RIDGE)
    hypers, r_mean, r_std, losses = fit_module.fit_gps(s, y, PERIODIC, RBF, settings)
    m = hypers.mean
    W, sin, cos, b = _lstsq_line(s, y)  # ridge 1e-6 of each feature's variance: ~ plain least squares
    for got, want in ((m.weight, W), (m.sin, sin), (m.cos, cos), (m.bias.numpy() - r_mean, b)):
        np.testing.assert_allclose(np.asarray(got), want, rtol=1e-4, atol=1e-6)
    if not wrap:
        baseline = fit_affine(s, y, RIDGE)
        np.testing.assert_array_equal(m.weight.numpy(), baseline.W)
        np.testing.assert_allclose(m.bias.numpy(), baseline.b + r_mean, rtol=1e-15, atol=1e-15)
    (targets, inner, (kernel, k_mean, k_std, k_losses)), = [c for c in calls if c[1].mean == "constant"]
    np.testing.assert_allclose(targets, y - (_line(hypers)(s) - r_mean), rtol=0, atol=1e-12)
    assert inner == replace(settings, mean="constant")
    assert {k: v for k, v in hypers.to_dict().items() if k != "mean"} == kernel.to_dict()
    assert losses == k_losses and np.array_equal(r_mean, k_mean) and np.array_equal(r_std, k_std)


@pytest.mark.parametrize("wrap", [True, False], ids=["theta_wraps", "theta_on_an_arc"])
def test_posterior_mean_and_jacobian_are_the_line_plus_the_residual_gp(wrap):
    """m(s) = h(s) + σ_r k(s, S) α on the residuals, and the fast path's mean and Jacobian equal
    the posterior's, its Jacobian autograd's and central differences'."""
    s, y = periodic_targets(25, 4)
    s = s if wrap else _narrow(s)
    hypers, r_mean, r_std, _ = _fit(s, y)
    post = GPPosterior(s, y, hypers, r_mean, r_std)
    line = _line(hypers)
    residual_gp = GPPosterior(s, y - line(s), replace(hypers, mean=None), np.zeros_like(r_mean), r_std)
    q = periodic_targets(30, 9)[0]
    np.testing.assert_allclose(post.mean(q), line(q) + residual_gp.mean(q), rtol=0, atol=1e-9 * np.abs(y).max())
    mean, jac = FastMeanJacobian(post)(q)
    np.testing.assert_allclose(mean, post.mean(q), rtol=0, atol=1e-9 * np.abs(y).max())
    qt = torch.as_tensor(q)
    auto = torch.func.vmap(torch.func.jacrev(lambda x: post.mean_torch(x[None])[0]))(qt).numpy()  # autograd
    np.testing.assert_allclose(jac, auto, rtol=0, atol=1e-9 * np.abs(auto).max())
    fd = central_jacobian(post.mean, q, 1e-4)  # (an outputscale of ~1e5 on long lengthscales: rounding below 1e-4)
    np.testing.assert_allclose(jac, fd, rtol=0, atol=1e-5 * np.abs(fd).max())


def test_far_from_the_data_it_is_the_line():
    s, y = periodic_targets(25, 4)
    hypers, r_mean, r_std, _ = _fit(s, y)
    far = periodic_targets(10, 5)[0] + np.array([0.0, 1e3, -1e3])  # thousands of lengthscales off in v, w
    np.testing.assert_allclose(GPPosterior(s, y, hypers, r_mean, r_std).mean(far), _line(hypers)(far), rtol=1e-12,
                               atol=1e-9)


@pytest.mark.parametrize("seed", [0, 1])
def test_with_as_many_points_as_the_line_has_parameters_it_predicts_what_the_line_does(seed):
    """4 points in 3 inputs, θ on an arc: the line fits them (almost) exactly, the residuals are
    tiny and the GP's correction is as small, near the data and far from it."""
    s, y = periodic_targets(4, seed)
    s = _narrow(s)
    hypers, r_mean, r_std, _ = _fit(s, y)
    line = fit_affine(s, y, RIDGE).mean
    q = periodic_targets(50, 20 + seed)[0] * np.array([0.1, 3.0, 3.0])
    pred = GPPosterior(s, y, hypers, r_mean, r_std).mean(q)
    scale = np.abs(line(q) - y.mean(0)).max()
    assert np.abs(pred - line(q)).max() < 1e-5 * scale


def test_the_band_holds_every_lengthscale_of_the_residual_fit_within_its_inputs_spread():
    """lengthscale_bounds (0.1, 1): each fitted (equivalent) lengthscale within [0.1, 1] × its input's
    training std, and the unbounded fit of the same points goes past it (the band binds)."""
    from pipeline.gp.kernel import lengthscales_in_spread

    s, y = periodic_targets(25, 4)
    bounded = np.array(lengthscales_in_spread(_fit(s, y, lengthscale_bounds=(0.1, 1.0))[0], s))
    assert (bounded >= 0.1 * (1 - 1e-9)).all() and (bounded <= 1.0 * (1 + 1e-9)).all(), bounded
    assert np.array(lengthscales_in_spread(_fit(s, y)[0], s)).max() > 1.0


def test_the_affine_mean_gp_takes_it_by_one_override_and_not_the_constant():
    with compose_config(["stage=fit", "model.gp_affine_mean=least_squares"]) as cfg:
        schema.check(cfg)
        assert schema.lengthscale_bounds(cfg.model, str(cfg.model.gp_affine_mean)) == (0.1, 1.0)
    with compose_config(["stage=fit", "model.gp_affine_mean=constant"]) as cfg:
        with pytest.raises(ConfigError) as err:
            schema.check(cfg)
    assert str(err.value).startswith("model.gp_affine_mean: "), str(err.value)
