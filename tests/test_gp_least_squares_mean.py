"""The least-squares prior mean (``mean="least_squares"``, pipeline/gp/fit.py): the affine
baseline's line (ridge least squares on s, the angle included) held fixed, the kernel fitted on
its residuals."""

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
from pipeline.gp.posterior import GPPosterior
from pipeline.linear_model import fit_affine

PERIODIC, RBF = [0], [1, 2]
RIDGE = 1e-6


def _fit(s, y, **kw):
    """The least-squares-mean fit, its noise floor 1e-4 (K's condition ~1e4: the posteriors below
    can be compared tightly)."""
    settings = fit_settings(restarts=2, max_iter=100, mean="least_squares", affine_ridge=RIDGE, noise_floor=1e-4, **kw)
    return fit_gps(s, y, PERIODIC, RBF, settings)


class _Line:
    """The affine baseline's line (pipeline.linear_model.fit_affine on s itself)."""

    def __init__(self, s, y):
        self.fit = fit_affine(s, y, RIDGE)

    def mean(self, q):
        return self.fit.mean(q)


def test_the_mean_is_the_least_squares_line_and_the_kernel_the_constant_fit_of_its_residuals(monkeypatch):
    from pipeline.gp import fit as fit_module

    s, y = periodic_targets(25, 4)
    calls = []
    real = fit_module.fit_gps

    def spy(inputs, targets, periodic_dims, rbf_dims, settings):
        result = real(inputs, targets, periodic_dims, rbf_dims, settings)
        calls.append((np.array(targets), settings, result))
        return result

    monkeypatch.setattr(fit_module, "fit_gps", spy)
    settings = fit_settings(restarts=2, max_iter=100, mean="least_squares", affine_ridge=RIDGE)
    hypers, r_mean, r_std, losses = fit_module.fit_gps(s, y, PERIODIC, RBF, settings)
    line = _Line(s, y)
    lstsq = np.linalg.lstsq(np.column_stack([s, np.ones(len(s))]), y, rcond=None)[0]  # ridge 1e-6: ~ plain
    np.testing.assert_allclose(line.fit.W, lstsq[:3].T, rtol=1e-4, atol=1e-6)
    m = hypers.mean
    np.testing.assert_allclose(m.weight.numpy(), line.fit.W, rtol=1e-12, atol=1e-14)  # the angle sloped too
    assert not m.sin.any() and not m.cos.any()
    # the kernel: the constant-mean fit (the same settings otherwise) of y minus the line
    (targets, inner, (kernel, k_mean, k_std, k_losses)), = [c for c in calls if c[1].mean == "constant"]
    np.testing.assert_allclose(targets, y - line.mean(s), rtol=0, atol=1e-12)
    assert inner == replace(settings, mean="constant")
    assert {k: v for k, v in hypers.to_dict().items() if k != "mean"} == kernel.to_dict()
    assert losses == k_losses and np.array_equal(r_mean, k_mean) and np.array_equal(r_std, k_std)
    np.testing.assert_allclose(m.bias.numpy(), line.fit.b + r_mean, rtol=1e-12, atol=1e-12)


def test_posterior_mean_and_jacobian_are_the_line_plus_the_residual_gp():
    """m(s) = W s + b + σ_r k(s, S) α on the residuals, and the fast path's mean and Jacobian equal
    the posterior's, its Jacobian autograd's and central differences'."""
    s, y = periodic_targets(25, 4)
    hypers, r_mean, r_std, _ = _fit(s, y)
    post = GPPosterior(s, y, hypers, r_mean, r_std)
    line = _Line(s, y)
    residual_gp = GPPosterior(s, y - line.mean(s), replace(hypers, mean=None), r_mean, r_std)
    q = periodic_targets(30, 9)[0]
    np.testing.assert_allclose(post.mean(q), line.mean(q) + residual_gp.mean(q), rtol=0, atol=1e-9 * np.abs(y).max())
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
    line = _Line(s, y)
    np.testing.assert_allclose(GPPosterior(s, y, hypers, r_mean, r_std).mean(far), line.mean(far), rtol=1e-12,
                               atol=1e-9)


@pytest.mark.parametrize("seed", [0, 1])
def test_with_as_many_points_as_the_line_has_parameters_it_predicts_what_the_line_does(seed):
    """4 points in 3 inputs: the line fits them (almost) exactly, the residuals are tiny and the
    GP's correction is as small, near the data and far from it."""
    s, y = periodic_targets(4, seed)
    hypers, r_mean, r_std, _ = _fit(s, y)
    line = _Line(s, y)
    q = periodic_targets(50, 20 + seed)[0] * np.array([1.0, 3.0, 3.0])
    pred = GPPosterior(s, y, hypers, r_mean, r_std).mean(q)
    scale = np.abs(line.mean(q) - y.mean(0)).max()
    assert np.abs(pred - line.mean(q)).max() < 1e-5 * scale


def test_the_affine_mean_gp_takes_it_by_one_override_and_not_the_constant():
    with compose_config(["stage=fit", "model.gp_affine_mean=least_squares"]) as cfg:
        schema.check(cfg)
        assert schema.lengthscale_bounds(cfg.model, str(cfg.model.gp_affine_mean)) is None
    with compose_config(["stage=fit", "model.gp_affine_mean=constant"]) as cfg:
        with pytest.raises(ConfigError) as err:
            schema.check(cfg)
    assert str(err.value).startswith("model.gp_affine_mean: "), str(err.value)
