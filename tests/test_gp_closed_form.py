"""The stages' fit engine (``FitSettings(engine="closed_form")``, :mod:`pipeline.gp.fit_closed_form`):
torch's L-BFGS on the closed-form marginal likelihood, against the same L-BFGS on GPyTorch's model
(``engine="gpytorch"``, the reference), from the same starts."""

from __future__ import annotations

import numpy as np
import pytest

from conftest import fit_settings, periodic_targets
from test_gp_batched import ENGINE_CASES, fit_with_engines

from pipeline import config as schema
from pipeline.gp.fit import ENGINES

# Per point. The two differ only in how the objective is computed (1e-15 apart), so the same
# L-BFGS path is followed up to rounding: measured gaps 4e-12 to 8e-9 on these five problems
# (the largest on the pendulum's affine mean), the closed form 2-4x faster (1.0-4.0 s against
# 1.9-12.1 s on one core).
LOSS_TOL = 1e-7
MEAN_TOL = 1e-5  # of the targets' std, at 200 held-out points


def test_the_engines_the_config_offers_are_the_fits():
    assert set(schema.FitEngine) == set(ENGINES)
    assert schema.ModelConfig().engine == "closed_form" == fit_settings().engine


@pytest.mark.parametrize(("mean", "bounds"), [("constant", None), ("affine", (0.1, float("inf"))),
                                               ("constant", (0.5, 2.0))])
def test_numpy_objective_equals_the_batched_one(mean, bounds):
    """NegMLL (numpy, one member) against BatchedNegMLL (torch, autograd through the constraints):
    loss and gradient at random raw θ, one coordinate in softplus's linear range (θ > 20), on the
    three constraint kinds (softplus, the noise floor's GreaterThan, the band's Interval)."""
    import torch

    from pipeline.gp.fit import _affine_kernel, _band
    from pipeline.gp.fit_closed_form import NegMLL, objective_for

    s, y = periodic_targets(25, 3)
    settings = fit_settings(mean=mean, lengthscale_bounds=bounds, noise_floor=1e-6)
    x = torch.as_tensor(s)
    ys = torch.as_tensor((y - y.mean(0)) / y.std(0)).T.contiguous()
    batched = objective_for(x, ys, [0], [1, 2], settings, _band(s, [0], [1, 2], settings),
                            _affine_kernel(x, [0], [1, 2], settings))
    thetas = np.random.default_rng(5).uniform(-2, 2, (6, 5))
    thetas[0, 0] = 23.0  # the outputscale past softplus's threshold
    for member in range(ys.shape[0]):
        numpy_objective = NegMLL(batched, member)
        for theta in thetas:
            loss, grad = batched(torch.as_tensor(theta)[None], torch.tensor([member]))
            np_loss, np_grad = numpy_objective(theta)
            assert np_loss == pytest.approx(float(loss[0]), rel=1e-12, abs=1e-14)
            np.testing.assert_allclose(np_grad, grad[0].numpy(), rtol=1e-9, atol=1e-12 * float(grad.abs().max()))


@pytest.mark.parametrize("kind", ["positive", "greater_than", "interval"])
def test_constraint_map_is_gpytorchs_transform_and_its_derivative(kind):
    """ConstraintMap's value and dv/dθ against the GPyTorch constraint's transform and torch's
    autograd through it, on both sides of softplus's threshold (θ = 20) and far out: to 1e-15."""
    import gpytorch
    import torch

    from pipeline.gp.mll_numpy import ConstraintMap

    from pipeline.gp.fit import _interval

    c = gpytorch.constraints
    constraint = {"positive": c.Positive(), "greater_than": c.GreaterThan(torch.tensor(1e-8, dtype=torch.float64)),
                  "interval": _interval((np.array([0.1]), np.array([5.0])))}[kind]  # the fits' band (exact float64)
    theta = np.array([-40.0, -5.0, 0.0, 3.0, 19.999, 20.0, 20.001, 23.0, 40.0])
    t = torch.tensor(theta, requires_grad=True)
    value_ref = constraint.transform(t)
    (deriv_ref,) = torch.autograd.grad(value_ref.sum(), t)
    value, deriv = ConstraintMap(constraint)(theta)
    np.testing.assert_allclose(value, value_ref.detach().numpy(), rtol=1e-15, atol=0)
    np.testing.assert_allclose(deriv, deriv_ref.numpy(), rtol=1e-15, atol=1e-300)


def test_constraint_map_refuses_what_it_does_not_map():
    """A constraint it has no numpy form of is an error, not a silently wrong transform: LessThan
    (an Interval subclass), a Positive on exp, a softplus with another threshold."""
    import gpytorch
    import torch

    from pipeline.gp.mll_numpy import ConstraintMap

    c = gpytorch.constraints
    for constraint in (c.LessThan(1.0), c.Positive(transform=torch.exp, inv_transform=torch.log),
                       c.Positive(transform=torch.nn.Softplus(threshold=10.0))):
        with pytest.raises(TypeError, match="no numpy map"):
            ConstraintMap(constraint)


def test_numpy_objective_reports_a_non_positive_definite_kernel():
    """Noise at its floor and a huge outputscale on repeated inputs: K is singular after the jitter
    schedule, so the loss is inf and the gradient NaN (the fit stops there)."""
    import torch

    from pipeline.gp.fit import _band
    from pipeline.gp.fit_closed_form import NegMLL, objective_for

    s, y = periodic_targets(6, 1)
    s = np.vstack([s, s])  # every input twice
    settings = fit_settings(noise_floor=1e-12)
    ys = torch.as_tensor(np.concatenate([y[:, 0], -y[:, 0]]))[None]
    batched = objective_for(torch.as_tensor(s), ys, [0], [1, 2], settings, _band(s, [0], [1, 2], settings), None)
    theta = np.array([1e13, -40.0, 0.0, 0.0, 0.0])
    loss, grad = NegMLL(batched)(theta)
    assert loss == float("inf") and np.isnan(grad).all()
    assert float(batched(torch.as_tensor(theta)[None], torch.tensor([0]))[0][0]) == float("inf")  # the same verdict


@pytest.mark.parametrize(("problem", "mean", "bounds", "restarts", "floor"), ENGINE_CASES)
def test_closed_form_fit_reaches_gpytorchs_optimum(problem, mean, bounds, restarts, floor):
    """Every output's best −MLL per point within LOSS_TOL of the reference's, the posterior means
    within MEAN_TOL, and the fitted affine mean (where there is one) the same."""
    out, truth = fit_with_engines(("gpytorch", "closed_form"), problem, mean, bounds, restarts, floor)
    (ref_loss, ref_mean, ref_h), (cf_loss, cf_mean, cf_h) = out["gpytorch"], out["closed_form"]
    np.testing.assert_allclose(cf_loss, ref_loss, rtol=0, atol=LOSS_TOL)
    assert np.all(np.abs(cf_mean - ref_mean).max(0) / truth.std(0) <= MEAN_TOL)
    assert (cf_h.mean is None) == (ref_h.mean is None) == (mean != "affine")
    if mean == "affine":
        np.testing.assert_allclose(cf_h.mean.weight, ref_h.mean.weight, rtol=1e-3, atol=1e-6)  # measured 3e-4


def test_a_restart_that_leaves_the_positive_definite_region_keeps_its_best_iterate(monkeypatch):
    """From its 12th evaluation on the objective reports K not positive definite (loss inf, as
    NegMLL does when the jitter schedule fails): the run stops there and returns the
    hyperparameters of the best of the 11 finite evaluations, at exactly that loss."""
    import torch

    from pipeline.gp import fit_closed_form as cf
    from pipeline.gp.fit import _band, _initial_lengthscales

    s, y = periodic_targets(20, 4)
    settings = fit_settings(restarts=1, max_iter=200)
    x = torch.as_tensor(s)
    yo = torch.as_tensor((y[:, 0] - y[:, 0].mean()) / y[:, 0].std())
    seen = []

    class FailsLater(cf.NegMLL):
        def __call__(self, theta):
            loss, grad = super().__call__(theta)
            if len(seen) >= 11:
                return float("inf"), np.full_like(grad, np.nan)
            seen.append((loss, theta.copy()))
            return loss, grad

    monkeypatch.setattr(cf, "NegMLL", FailsLater)
    start = _initial_lengthscales(np.ptp(s, 0), [0], [1, 2], settings, np.random.default_rng([0, 0]))[0]
    band = _band(s, [0], [1, 2], settings)
    hypers, loss = cf.fit_restart_closed_form(x, yo, [0], [1, 2], settings, start, band, None)
    assert len(seen) == 11
    best_loss, best_theta = min(seen, key=lambda e: e[0])
    assert loss == best_loss and loss < seen[0][0]
    values = cf.objective_for(x, yo[None], [0], [1, 2], settings, band, None).values(torch.as_tensor(best_theta)[None])
    assert hypers["outputscale"] == float(values["outputscale"][0]) and hypers["noise"] == float(values["noise"][0])
