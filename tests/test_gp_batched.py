"""The batched GP fit (``FitSettings(engine="batched")``, :mod:`pipeline.gp.fit_batched`) against the
per-output fit: its objective against GPyTorch's, and its best negative MLL per output and its
posterior against the per-output fit's, on pendulum-like and segway-sized data.
"""

from __future__ import annotations

import gpytorch
import numpy as np
import pytest
import torch

from conftest import fit_settings, periodic_targets

from pipeline.gp.fit import _affine_kernel, _band, _interval, _TrainingGP, fit_gps
from pipeline.gp.fit_batched import BatchedNegMLL
from pipeline.gp.posterior import GPPosterior

AFFINE_BAND = (0.1, float("inf"))  # the affine mean's default band (conf/model/gp.yaml)

# Per point. Both fits run the same objective from the same starts, but their line searches
# (torch's strong Wolfe per output; a batched Armijo search with doubling) take different paths,
# and a restart may end in another local optimum. Measured best-of-restarts gaps (batched −
# per-output) where both reach the same optimum: ≤ 3e-10 (noise floor 1e-4; the segway-sized
# constant fit), 7.5e-7 (pendulum, floor 1e-8, band [0.5, 2], a lengthscale on its bound); the
# segway-sized affine fit (2 restarts) reaches a lower optimum on 2 of 5 outputs (−2.1e-3, −5.7e-3).
# LOSS_TOL: one-sided on every output; two-sided (the same optimum) on all pendulum outputs and
# on at least 3 of 5 segway ones.
LOSS_TOL = 1e-5
# Where both reach the same optimum the posterior means at 200 held-out points agree to this
# fraction of the target std: measured ≤ 3.5e-6.
MEAN_TOL = 1e-4


def _segway(n: int, seed: int):
    """Segway-sized: 7 inputs (input 0 an angle), 5 outputs, one fixed random smooth map plus noise
    of std 0.01; ``seed`` draws the points only."""
    rng, fn = np.random.default_rng(seed), np.random.default_rng(99)
    s = rng.uniform(-1, 1, (n, 7))
    s[:, 0] *= np.pi
    W, a = fn.normal(size=(7, 5)) * 0.5, fn.normal(size=5)
    y = (np.sin(s[:, :1]) * a + s @ W + 0.3 * np.cos(2 * s[:, 1:2]) * s[:, 2:3] + 0.3 * s[:, 3:4] * s[:, 4:5]
         + 0.01 * rng.normal(size=(n, 5)))
    return s, y


PROBLEMS = {"pendulum": (periodic_targets, 34, [0], [1, 2]), "segway": (_segway, 100, [0], [1, 2, 3, 4, 5, 6])}


@pytest.mark.parametrize(("mean", "bounds"), [("constant", None), ("affine", AFFINE_BAND), ("constant", (0.5, 2.0))])
def test_objective_and_gradient_equal_gpytorch(mean, bounds):
    """The batched −MLL per point and its gradient in the raw parameters equal GPyTorch's
    ExactMarginalLogLikelihood on the per-output model (fused kernel, affine kernel, constraints),
    member by member, at random raw parameters. Measured: loss 1e-15, gradient 1e-13 relative."""
    s, y = periodic_targets(30, 3)
    P, R = [0], [1, 2]
    settings = fit_settings(mean=mean, lengthscale_bounds=bounds, noise_floor=1e-6)
    x = torch.as_tensor(s)
    band = _band(s, P, R, settings)
    affine = _affine_kernel(x, P, R, settings)
    ys = torch.as_tensor((y - y.mean(0)) / y.std(0)).T.contiguous()
    constraints = {"outputscale": gpytorch.constraints.Positive(),
                   "noise": gpytorch.constraints.GreaterThan(torch.tensor(1e-6, dtype=torch.float64)),
                   "periodic": _interval(band.periodic) or gpytorch.constraints.Positive(),
                   "rbf": _interval(band.rbf) or gpytorch.constraints.Positive()}
    covar = None if affine is None else affine.prior_var * affine.features(x) @ affine.features(x).T
    objective = BatchedNegMLL(x, ys, P, R, settings.period, constraints, covar)
    theta = torch.as_tensor(np.random.default_rng(4).uniform(-2, 2, (2, 2 + len(P) + len(R))))
    loss, grad = objective(theta, torch.arange(2))
    for o in range(2):
        likelihood = gpytorch.likelihoods.GaussianLikelihood(noise_constraint=constraints["noise"])
        model = _TrainingGP(x, ys[o], likelihood, P, R, settings.period, band, affine).double()
        kernel = model.covar_module
        with torch.no_grad():
            kernel.raw_outputscale.copy_(theta[o, 0])
            likelihood.raw_noise.copy_(theta[o, 1].reshape(1))
            kernel.raw_periodic_lengthscale.copy_(theta[o, 2:3])
            kernel.raw_rbf_lengthscale.copy_(theta[o, 3:])
        model.train(); likelihood.train()
        ref = -gpytorch.mlls.ExactMarginalLogLikelihood(likelihood, model)(model(x), ys[o])
        ref.backward()
        ref_grad = torch.cat([kernel.raw_outputscale.grad.reshape(1), likelihood.raw_noise.grad.reshape(1),
                              kernel.raw_periodic_lengthscale.grad.reshape(-1),
                              kernel.raw_rbf_lengthscale.grad.reshape(-1)])
        assert float(loss[o]) == pytest.approx(float(ref.detach()), rel=1e-10, abs=1e-12)
        torch.testing.assert_close(grad[o], ref_grad, rtol=1e-8, atol=1e-10 * float(ref_grad.abs().max()))


def fit_with_engines(engines, problem: str, mean: str, bounds, restarts: int, floor: float):
    """One fit of ``problem`` (an ENGINE_CASES row) per engine: {engine: (−MLL per point per
    output, posterior mean at 200 held-out points, hypers)}, and the held-out targets."""
    gen, n, P, R = PROBLEMS[problem]
    s, y = gen(n, 0)
    q, truth = gen(200, 1)
    kw = dict(restarts=restarts, max_iter=200, mean=mean, lengthscale_bounds=bounds, noise_floor=floor,
              noise_init=max(1e-4, 2 * floor))
    out = {}
    for engine in engines:
        hypers, y_mean, y_std, losses = fit_gps(s, y, P, R, fit_settings(engine=engine, **kw))
        out[engine] = (np.array(losses), GPPosterior(s, y, hypers, y_mean, y_std).mean(q), hypers)
    return out, truth


# (problem, mean, lengthscale band, restarts, noise floor): the fits the engines are compared on
ENGINE_CASES = [
    ("pendulum", "constant", None, 3, 1e-4),
    ("pendulum", "affine", AFFINE_BAND, 3, 1e-4),
    ("pendulum", "constant", (0.5, 2.0), 3, 1e-8),
    ("segway", "constant", None, 2, 1e-8),
    ("segway", "affine", AFFINE_BAND, 2, 1e-8),
]


@pytest.mark.parametrize(("problem", "mean", "bounds", "restarts", "floor"), ENGINE_CASES)
def test_batched_fit_reaches_the_per_output_optimum(problem, mean, bounds, restarts, floor):
    """Per output, the batched fit's best −MLL per point is at most LOSS_TOL above the per-output
    fit's, and within LOSS_TOL of it on every pendulum output and 3 of 5 segway ones; where the two
    agree, the posterior means at 200 held-out points agree to MEAN_TOL of the targets' std."""
    out, truth = fit_with_engines(("gpytorch", "batched"), problem, mean, bounds, restarts, floor)
    (per_loss, per_mean, _), (bat_loss, bat_mean, hypers) = out["gpytorch"], out["batched"]
    gap = bat_loss - per_loss
    assert np.all(gap <= LOSS_TOL), gap
    same = np.abs(gap) <= LOSS_TOL
    assert same.sum() >= 3 if problem == "segway" else same.all(), gap
    scale = truth.std(0)
    err = np.abs(bat_mean - per_mean).max(0) / scale
    assert np.all(err[same] <= MEAN_TOL), err
    assert torch.isfinite(hypers.outputscale).all() and (hypers.noise >= floor * (1 - 1e-6)).all()
    assert (mean == "affine") == (hypers.mean is not None)


def test_the_loss_bound_can_fail():
    """Stopped after 3 iterations the batched fit misses the optimum by far more than LOSS_TOL: the
    comparison above does detect an unconverged fit (measured gap 0.95, 1.04 per point)."""
    s, y = periodic_targets(34, 0)
    kw = dict(restarts=2, mean="constant", noise_floor=1e-4, noise_init=1e-4)
    _, _, _, good = fit_gps(s, y, [0], [1, 2], fit_settings(max_iter=200, engine="gpytorch", **kw))
    _, _, _, early = fit_gps(s, y, [0], [1, 2], fit_settings(max_iter=3, engine="batched", **kw))
    assert np.all(np.array(early) - np.array(good) > 100 * LOSS_TOL), (early, good)


@pytest.mark.parametrize("engine", ["batched", "closed_form"])
def test_affine_mean_fit_is_independent_of_the_worker_count(engine):
    """The batch runs in the calling process, the closed-form tasks in forked workers: workers =
    1 and 2 give the same bits either way."""
    s, y = periodic_targets(20, 2)
    fits = [fit_gps(s, y, [0], [1, 2], fit_settings(restarts=2, max_iter=30, mean="affine",
                                                    lengthscale_bounds=AFFINE_BAND, engine=engine, workers=w))
            for w in (1, 2)]
    (h1, m1, s1, l1), (h2, m2, s2, l2) = fits
    assert h1.to_dict() == h2.to_dict() and l1 == l2
    np.testing.assert_array_equal(m1, m2)
    np.testing.assert_array_equal(s1, s2)


@pytest.mark.parametrize(("periodic_dims", "rbf_dims"), [([], [0, 1]), ([0, 1], [])])
@pytest.mark.parametrize("mean", ["constant", "affine"])
def test_layouts_without_periodic_or_rbf_inputs(periodic_dims, rbf_dims, mean):
    """Only RBF or only periodic inputs: with enough restarts, the batched fit is nowhere worse
    than the per-output one. The two optimisers (a vectorised BFGS, L-BFGS-B per run) can settle in
    different local optima from the same starts: with 2 restarts, output 1 of the periodic-only
    layout (constant mean) ended at −1.51 batched against −1.95 per output on the pinned AVX2
    kernels (pipeline.CPU_NEUTRAL_NUMERICS; −0.05 the other way on the default ones); with 6 both
    reach the lower basin (−1.99 batched)."""
    rng = np.random.default_rng(0)
    s = rng.uniform(-1, 1, (15, 2))
    y = np.column_stack([np.sin(2 * s[:, 0]) + s[:, 1], np.cos(s[:, 1])])
    kw = dict(restarts=6, max_iter=200, mean=mean, noise_floor=1e-4)
    per = fit_gps(s, y, periodic_dims, rbf_dims, fit_settings(engine="gpytorch", **kw))[3]
    bat = fit_gps(s, y, periodic_dims, rbf_dims, fit_settings(engine="batched", **kw))[3]
    assert np.all(np.array(bat) - np.array(per) <= LOSS_TOL), (bat, per)
