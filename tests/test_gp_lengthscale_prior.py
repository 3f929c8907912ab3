"""The log-normal lengthscale prior (``FitSettings.lengthscale_prior``, pipeline/gp/lengthscale_prior.py):
its value against the log-normal density, its gradient through each engine's objective against
central differences, the three engines' MAP optimum, and what it is for: a fit on a few points
that no longer prunes an input."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from conftest import fit_settings, periodic_targets

from pipeline.gp.fit import _affine_kernel, _band, fit_gps
from pipeline.gp.fit_closed_form import NegMLL, objective_for
from pipeline.gp.kernel import lengthscales_in_spread
from pipeline.gp.lengthscale_prior import LengthscalePrior

PRIOR = (30.0, 1.5)


def test_the_value_is_the_log_normal_densitys_exponent_per_point_in_both_forms():
    s, _ = periodic_targets(20, 0)
    prior = LengthscalePrior.of(s, [0], [1, 2], *PRIOR, period=2 * np.pi)
    std = s.std(0)
    lam, ell = np.array([0.7]), np.array([3.0, 0.2])
    ell_eq = np.concatenate([2 * np.pi * np.sqrt(lam) / (2 * np.pi), ell])  # p √λ / 2π, then the RBF ℓ
    z = np.log(ell_eq / (PRIOR[0] * std))
    want = float((z ** 2).sum()) / (2 * PRIOR[1] ** 2) / len(s)
    value, d_lam, d_ell = prior.value_and_grad(lam, ell)
    assert value == pytest.approx(want, rel=1e-13)
    assert float(prior.value_torch(torch.as_tensor(lam)[None], torch.as_tensor(ell)[None])[0]) == pytest.approx(
        want, rel=1e-13)
    h = 1e-6
    for k, (vector, grad) in enumerate(((lam, d_lam), (ell, d_ell))):
        for j in range(len(vector)):
            up, down = [lam.copy(), ell.copy()], [lam.copy(), ell.copy()]
            up[k][j] += h
            down[k][j] -= h
            fd = (prior.value_and_grad(*up)[0] - prior.value_and_grad(*down)[0]) / (2 * h)
            assert grad[j] == pytest.approx(fd, rel=1e-6)
    at_median = prior.value_and_grad(np.array([(PRIOR[0] * std[0]) ** 2]), PRIOR[0] * std[1:])  # p = 2π: ℓ_eq = √λ
    assert at_median[0] == pytest.approx(0.0, abs=1e-24)


@pytest.mark.parametrize("mean", ["constant", "affine"])
def test_the_objectives_gradient_with_the_prior_is_its_derivative_and_the_two_forms_agree(mean):
    s, y = periodic_targets(25, 3)
    settings = fit_settings(mean=mean, lengthscale_prior=PRIOR, noise_floor=1e-6)
    plain = fit_settings(mean=mean, noise_floor=1e-6)
    x = torch.as_tensor(s)
    ys = torch.as_tensor((y - y.mean(0)) / y.std(0)).T.contiguous()
    band = _band(s, [0], [1, 2], settings)
    batched = objective_for(x, ys, [0], [1, 2], settings, band, _affine_kernel(x, [0], [1, 2], settings))
    without = objective_for(x, ys, [0], [1, 2], plain, band, _affine_kernel(x, [0], [1, 2], plain))
    f = NegMLL(batched, 0)
    for theta in np.random.default_rng(2).uniform(-2, 2, (4, 5)):
        loss, grad = f(theta)
        t_loss, t_grad = batched(torch.as_tensor(theta)[None], torch.tensor([0]))
        assert loss == pytest.approx(float(t_loss[0]), rel=1e-12)
        np.testing.assert_allclose(grad, t_grad[0].numpy(), rtol=1e-9, atol=1e-12)
        v, _ = f.values(theta)
        added = batched.prior.value_and_grad(v[2:3], v[3:])[0]
        assert added > 0 and loss == pytest.approx(NegMLL(without, 0)(theta)[0] + added, rel=1e-12)
        fd = np.array([(f(theta + e)[0] - f(theta - e)[0]) / 2e-6 for e in 1e-6 * np.eye(5)])
        np.testing.assert_allclose(grad, fd, rtol=1e-5, atol=1e-7)


@pytest.mark.parametrize("mean", ["constant", "affine"])
def test_the_three_engines_reach_the_same_map_optimum(mean):
    s, y = periodic_targets(20, 4)
    losses = {}
    for engine in ("gpytorch", "closed_form", "batched"):
        settings = fit_settings(mean=mean, engine=engine, restarts=2, lengthscale_prior=PRIOR, noise_floor=1e-6)
        losses[engine] = np.array(fit_gps(s, y, [0], [1, 2], settings)[3])
    # the same L-BFGS on the same objective up to rounding (measured gap 8e-7 with the affine mean)
    np.testing.assert_allclose(losses["closed_form"], losses["gpytorch"], rtol=0, atol=2e-6)
    np.testing.assert_allclose(losses["batched"], losses["gpytorch"], rtol=0, atol=1e-5)


def test_on_a_handful_of_points_the_prior_keeps_every_input_in_the_model():
    """Eight points in five inputs, the target a line in all five (slopes 1 to 0.1) plus a little
    curvature: ML-II switches two inputs off (lengthscales past 1e5 × std) and the posterior mean's
    slopes miss the line's by more than 1; with the prior every lengthscale stays within e^{3s} of
    the median and the slopes come within 0.1 (this configuration, rng 1, is one such case:
    on others ML-II keeps every input, or the prior keeps the lengthscales but not the slope)."""
    from pipeline.gp.posterior import GPPosterior

    rng = np.random.default_rng(1)
    s = rng.uniform(-1, 1, (8, 5))
    slopes = np.array([1.0, 0.5, 0.3, 0.2, 0.1])
    y = (s @ slopes + 0.1 * s[:, 0] ** 2)[:, None]
    q = rng.uniform(-0.5, 0.5, (20, 5))
    fits = {}
    for prior in (None, PRIOR):
        hypers, y_mean, y_std, _ = fit_gps(s, y, [], list(range(5)),
                                           fit_settings(restarts=3, max_iter=200, noise_floor=1e-6, lengthscale_prior=prior))
        _, jac = GPPosterior(s, y, hypers, y_mean, y_std).mean_and_jacobian(q)
        fits[prior] = np.array(lengthscales_in_spread(hypers, s))[0], np.abs(jac[:, 0, :] - slopes).max()
    (plain, plain_error), (kept, error) = fits[None], fits[PRIOR]
    assert (plain > 1e5).sum() == 2 and plain_error > 1.0, (plain, plain_error)
    assert (np.abs(np.log(kept / PRIOR[0])) < 3 * PRIOR[1]).all() and error < 0.1, (kept, error)


def test_settings_refuse_a_non_positive_prior():
    for bad in ((0.0, 1.0), (30.0, -1.0), (math.nan, 1.0)):
        with pytest.raises(ValueError, match="lengthscale_prior"):
            fit_settings(lengthscale_prior=bad)


def test_the_config_gives_each_mean_its_prior_and_refuses_a_malformed_one():
    from conftest import compose_config

    from pipeline import config as schema
    from pipeline.errors import ConfigError
    from stages import factories

    with compose_config(["stage=fit", "model.lengthscale_prior.affine=[30.0,1.5]"]) as cfg:
        schema.check(cfg)
        assert factories.fit_settings(cfg, "affine", "d").lengthscale_prior == (30.0, 1.5)
        assert factories.fit_settings(cfg, "constant", "d").lengthscale_prior is None  # off by default
    for bad, problem in (("[30.0]", "has 1 values"), ("[30.0,0.0]", "[1]"), ("[-1.0,1.5]", "[0]")):
        with compose_config(["stage=fit", f"model.lengthscale_prior.constant={bad}"]) as cfg:
            with pytest.raises(ConfigError) as err:
                schema.check(cfg)
        assert str(err.value).startswith("model.lengthscale_prior.constant") and problem in str(err.value), str(err.value)
