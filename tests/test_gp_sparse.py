"""The sparse GP (pipeline/gp/sparse.py): its bound against GPyTorch's SGPR, its posterior against
the exact GP's (Z = X) and GPyTorch's SGPR prediction, its mean and Jacobian through the fast path,
and its bound fit."""

from __future__ import annotations

import gpytorch
import numpy as np
import pytest
import torch

from conftest import central_jacobian, fit_settings, periodic_targets

from pipeline.gp.fast import FastMeanJacobian
from pipeline.gp.fit import fit_gps
from pipeline.gp.posterior import GPPosterior
from pipeline.gp.sparse_bound_numpy import NegBound
from pipeline.gp.sparse import (SparseGPPosterior, SparseSettings, exact_mean_and_jacobian, fit_sparse_hypers,
                                neg_bound_per_point, one_output, restandardised)


@pytest.fixture(scope="module")
def problem():
    """400 noisy points of the two periodic targets, the exact GP's hyperparameters fitted on 60
    of them (the inducing points), standardisation by all 400. (With less noise K_ZZ gets nearly
    singular, and the bound depends on the jitter at 1e-4: see the module's docstring.)"""
    s, y = periodic_targets(400, 3)
    y = y + 0.05 * np.random.default_rng(4).standard_normal(y.shape)
    rows = np.arange(0, 400, 400 // 60)[:60]
    hypers, _, y_std_sub, _ = fit_gps(s[rows], y[rows], [0], [1, 2], fit_settings(restarts=2))
    y_mean, y_std = y.mean(0), y.std(0)
    return s, y, rows, restandardised(hypers, y_std_sub, y_std), y_mean, y_std


def _sgpr(h, o, X, r, Z):
    """GPyTorch's SGPR for output o: InducingPointKernel over ScaleKernel(Periodic × RBF), train mode."""
    likelihood = gpytorch.likelihoods.GaussianLikelihood(
        noise_constraint=gpytorch.constraints.GreaterThan(torch.tensor(0.0, dtype=torch.float64))).double()
    periodic = gpytorch.kernels.PeriodicKernel(active_dims=(0,), ard_num_dims=1)
    rbf = gpytorch.kernels.RBFKernel(active_dims=(1, 2), ard_num_dims=2)
    base = gpytorch.kernels.ScaleKernel(gpytorch.kernels.ProductKernel(periodic, rbf)).double()
    with torch.no_grad():
        likelihood.noise = h.noise[o]
        base.outputscale = h.outputscale[o]
        periodic.period_length = h.period[o][None]
        periodic.lengthscale = h.periodic_lengthscale[o][None]
        rbf.lengthscale = h.rbf_lengthscale[o][None]

    class SGPR(gpytorch.models.ExactGP):
        def __init__(self):
            super().__init__(X, r, likelihood)
            self.mean_module = gpytorch.means.ZeroMean()
            self.covar_module = gpytorch.kernels.InducingPointKernel(base, Z.clone(), likelihood)

        def forward(self, x):
            return gpytorch.distributions.MultivariateNormal(self.mean_module(x), self.covar_module(x))

    return SGPR().double(), likelihood


def test_the_bound_is_gpytorchs_sgpr_objective(problem):
    """−F/N equals −ExactMarginalLogLikelihood of GPyTorch's InducingPointKernel model (its added
    trace term included) per output, to 1e-7 (neither adds a jitter where K_ZZ's factor succeeds)."""
    s, y, rows, h, y_mean, y_std = problem
    X, Z = torch.as_tensor(s), torch.as_tensor(s[rows])
    r = torch.as_tensor((y - y_mean) / y_std)
    ours = neg_bound_per_point(h, Z, X, r)
    for o in range(2):
        model, likelihood = _sgpr(h, o, X, r[:, o], Z)
        model.train(); likelihood.train()
        mll = gpytorch.mlls.ExactMarginalLogLikelihood(likelihood, model)
        with gpytorch.settings.max_cholesky_size(10**6), torch.no_grad():
            ref = -float(mll(model(X), r[:, o]))
        assert abs(float(ours[o]) - ref) <= 1e-7, (o, float(ours[o]), ref)


def test_the_posterior_mean_is_gpytorchs_sgpr_prediction(problem):
    """GPyTorch's SGPR prediction without its diagonal correction (with it, prediction adds
    diag(K − Q) to the training covariance: FITC's mean, not the bound's q(f))."""
    s, y, rows, h, y_mean, y_std = problem
    X, Z = torch.as_tensor(s), torch.as_tensor(s[rows])
    r = torch.as_tensor((y - y_mean) / y_std)
    post = SparseGPPosterior(s, y, s[rows], h, y_mean, y_std)
    query = periodic_targets(50, 9)[0]
    ours = post.mean(query)
    for o in range(2):
        model, likelihood = _sgpr(h, o, X, r[:, o], Z)
        model.eval(); likelihood.eval()
        with (gpytorch.settings.max_cholesky_size(10**6), gpytorch.settings.sgpr_diagonal_correction(False),
              torch.no_grad()):
            ref = y_mean[o] + y_std[o] * model(torch.as_tensor(query)).mean.numpy()
        np.testing.assert_allclose(ours[:, o], ref, rtol=0, atol=1e-6 * y_std[o])


def test_with_every_point_inducing_it_is_the_exact_gp(problem):
    """Z = X: the collapsed posterior's mean and variance are the exact GP's."""
    s, y, _, h, y_mean, y_std = problem
    s, y = s[:150], y[:150]
    sparse, exact = SparseGPPosterior(s, y, s, h, y_mean, y_std), GPPosterior(s, y, h, y_mean, y_std)
    query = periodic_targets(40, 11)[0]
    np.testing.assert_allclose(sparse.mean(query), exact.mean(query), rtol=0, atol=1e-6 * y_std.max())
    np.testing.assert_allclose(sparse.variance(query), exact.variance(query), rtol=1e-4, atol=1e-9 * y_std.max() ** 2)


def test_more_inducing_points_bring_mean_jacobian_and_variance_to_the_exact_gp(problem):
    """15, 60, 200 inducing points on the 400: the mean, Jacobian and variance errors against
    the exact GP on all 400 points (same hyperparameters) fall as m grows."""
    s, y, _, h, y_mean, y_std = problem
    query = periodic_targets(60, 12)[0]
    exact_m, exact_j = exact_mean_and_jacobian(s, y, h, y_mean, y_std, query)
    exact_var = GPPosterior(s, y, h, y_mean, y_std).variance(query)
    errors = []
    for m in (15, 60, 200):
        post = SparseGPPosterior(s, y, s[np.linspace(0, len(s) - 1, m).astype(int)], h, y_mean, y_std)
        mean, jac = FastMeanJacobian(post)(query)
        errors.append((np.abs(mean - exact_m).max(), np.abs(jac - exact_j).max(),
                       np.abs(post.variance(query) - exact_var).max()))
    for kind in range(3):
        assert errors[0][kind] > errors[1][kind] > errors[2][kind], (kind, errors)


def test_the_fast_path_gives_the_sparse_mean_and_jacobian(problem):
    """FastMeanJacobian on the sparse posterior: its mean and the closed-form Jacobian, against
    central differences of that mean and autograd of the torch expression."""
    s, y, rows, h, y_mean, y_std = problem
    post = SparseGPPosterior(s, y, s[rows], h, y_mean, y_std)
    fast = FastMeanJacobian(post)
    query = periodic_targets(30, 13)[0]
    m, jac = fast(query)
    np.testing.assert_allclose(m, post.mean(query), rtol=0, atol=1e-9 * y_std.max())  # measured 3e-11
    np.testing.assert_allclose(jac, central_jacobian(post.mean, query, 1e-4), rtol=0, atol=1e-6 * y_std.max())
    _, closed = post.mean_and_jacobian(query)
    np.testing.assert_allclose(jac, closed, rtol=0, atol=1e-9 * y_std.max())


def test_the_exact_reference_split_by_output_is_the_joint_posterior(problem):
    """One output per worker: the same mean and Jacobian as GPPosterior over all outputs at once,
    for one worker and two."""
    s, y, _, h, y_mean, y_std = problem
    s, y = s[:120], y[:120]
    query = periodic_targets(20, 14)[0]
    ref_m, ref_j = GPPosterior(s, y, h, y_mean, y_std).mean_and_jacobian(query)
    for workers in (1, 2):
        m, jac = exact_mean_and_jacobian(s, y, h, y_mean, y_std, query, workers)
        np.testing.assert_allclose(m, ref_m, rtol=0, atol=1e-10 * y_std.max())  # rounding: 8e-12 measured
        np.testing.assert_allclose(jac, ref_j, rtol=0, atol=1e-9 * y_std.max())


def test_the_bound_fit_raises_the_bound_and_does_not_depend_on_the_workers(problem):
    """subset keeps the start; bound lowers −F/N on every output, the same on 1 and 2 workers,
    with the noise at or above its floor."""
    s, y, rows, h, y_mean, y_std = problem
    start = neg_bound_per_point(h, torch.as_tensor(s[rows]), torch.as_tensor(s),
                                torch.as_tensor((y - y_mean) / y_std)).tolist()
    kept, kept_loss, _ = fit_sparse_hypers(s, y, s[rows], h, y_mean, y_std, SparseSettings(hypers="subset"))
    assert kept is h and kept_loss == pytest.approx(start, abs=0)
    one, loss1, _ = fit_sparse_hypers(s, y, s[rows], h, y_mean, y_std, SparseSettings(max_iter=30, workers=1))
    two, loss2, _ = fit_sparse_hypers(s, y, s[rows], h, y_mean, y_std, SparseSettings(max_iter=30, workers=2))
    assert loss1 == loss2 and torch.equal(one.rbf_lengthscale, two.rbf_lengthscale)
    assert all(a < b - 1e-4 for a, b in zip(loss1, start)), (loss1, start)
    assert bool((one.noise >= 1e-8).all())


@pytest.mark.parametrize("case", ["plain", "band", "jitter"])
def test_the_closed_form_bound_and_gradient_are_the_formula_and_its_autograd(problem, case):
    """NegBound (what the bound fit evaluates) against neg_bound_per_point, the module's formula,
    and autograd through it and the constraints, at the start and at perturbed θ: with the
    softplus constraints, with the lengthscale band's sigmoid, and with K_ZZ needing a jitter."""
    from pipeline.gp.fit import _Band, lengthscale_band
    from pipeline.gp.fit_batched import BatchedNegMLL, constrained_values, fit_constraints, raw_parameters
    from pipeline.gp.kernel import kernel_matrix, pair_features
    from pipeline.gp.sparse import FactorError, _bound

    s, y, rows, h, y_mean, y_std = problem
    Z = np.vstack([s[rows], s[rows[:1]] + 1e-9]) if case == "jitter" else s[rows]
    X, Zt = torch.as_tensor(s), torch.as_tensor(Z)
    h0 = one_output(h, 1)
    r = torch.as_tensor((y[:, 1] - y_mean[1]) / y_std[1])
    band = lengthscale_band(Z, [0], [1, 2], (0.05, 20.0), float(h0.period[0, 0])) if case == "band" else _Band(None, None)
    constraints = fit_constraints(1e-8, band)
    _, jitter = _bound(kernel_matrix(h0, Zt, Zt), kernel_matrix(h0, Zt, X), h0.outputscale, h0.noise, r[:, None])
    assert (float(jitter[0]) > 0) == (case == "jitter")
    period = h0.period[0]
    bound = NegBound(pair_features(Zt, Zt, [0], [1, 2], period).numpy(), pair_features(X, Zt, [0], [1, 2], period).numpy(),
                     r.numpy(), float(jitter[0]), constraints, 1, FactorError)
    theta0 = raw_parameters(constraints, h0.outputscale, h0.noise, h0.periodic_lengthscale, h0.rbf_lengthscale)[0]
    rng = np.random.default_rng(7)
    for step in (0.0, 0.2, 0.5):
        theta = (theta0 + step * torch.as_tensor(rng.standard_normal(theta0.shape))).requires_grad_(True)
        v = constrained_values(constraints, 1, 2, theta[None])
        hv = _with_values(h0, v)
        reference = neg_bound_per_point(hv, Zt, X, r[:, None], jitter)[0]
        (grad,) = torch.autograd.grad(reference, theta)
        loss, g = bound(theta.detach().numpy())
        # two roundings of an ill-conditioned K_ZZ: measured ≤ 2.5e-10 (value), ≤ 3e-8 of the largest
        # gradient entry; tolerances 10×
        assert loss == pytest.approx(float(reference), rel=3e-9)
        np.testing.assert_allclose(g, grad.numpy(), rtol=0, atol=3e-7 * float(grad.abs().max()))


def test_the_closed_form_bound_stops_where_k_zz_has_no_factor(problem):
    """Lengthscales far past the data make K_ZZ a matrix of ones: without a jitter its factor fails,
    and NegBound raises the fit's stop (FactorError), as the torch form does."""
    from pipeline.gp.fit import _Band
    from pipeline.gp.fit_batched import fit_constraints, raw_parameters
    from pipeline.gp.kernel import pair_features
    from pipeline.gp.sparse import FactorError

    s, y, rows, h, y_mean, y_std = problem
    X, Z, h0 = torch.as_tensor(s), torch.as_tensor(s[rows]), one_output(h, 0)
    constraints = fit_constraints(1e-8, _Band(None, None))
    bound = NegBound(pair_features(Z, Z, [0], [1, 2], h0.period[0]).numpy(),
                     pair_features(X, Z, [0], [1, 2], h0.period[0]).numpy(),
                     (y[:, 0] - y_mean[0]) / y_std[0], 0.0, constraints, 1, FactorError)
    far = raw_parameters(constraints, h0.outputscale, h0.noise, h0.periodic_lengthscale * 1e12,
                         h0.rbf_lengthscale * 1e12)[0].numpy()
    with pytest.raises(FactorError, match="K_ZZ"):
        bound(far)


def _with_values(h0, v):
    """h0 with the constrained values v of one θ (as tensors in autograd's graph)."""
    import dataclasses

    return dataclasses.replace(h0, outputscale=v["outputscale"], noise=v["noise"], periodic_lengthscale=v["periodic"],
                               rbf_lengthscale=v["rbf"])


def test_pair_features_give_the_kernel(problem):
    """σ² exp(C F) of pair_features is kernel_matrix (what the bound fit evaluates is the kernel)."""
    from pipeline.gp.fit_batched import BatchedNegMLL
    from pipeline.gp.kernel import kernel_matrix, pair_features

    s, _, rows, h, _, _ = problem
    Z, X, h0 = torch.as_tensor(s[rows]), torch.as_tensor(s[:90]), one_output(h, 1)
    F = pair_features(Z, X, [0], [1, 2], h0.period[0])
    rates = BatchedNegMLL.rates({"noise": h0.noise, "periodic": h0.periodic_lengthscale, "rbf": h0.rbf_lengthscale})
    K = (h0.outputscale * torch.exp(rates[0] @ F)).reshape(len(Z), len(X))
    np.testing.assert_allclose(K.numpy(), kernel_matrix(h0, Z, X)[0].numpy(), rtol=1e-13, atol=0)


def test_the_bound_fit_keeps_the_lengthscale_band(problem):
    """With lengthscale bounds (× each input's std on Z), the fitted lengthscales stay inside them."""
    from pipeline.gp.kernel import lengthscales_in_spread

    s, y, rows, h, y_mean, y_std = problem
    band = (0.5, 1.0)
    hypers, _, std_sub, _ = fit_gps(s[rows], y[rows], [0], [1, 2], fit_settings(lengthscale_bounds=band))
    start = restandardised(hypers, std_sub, y_std)
    fitted, _, _ = fit_sparse_hypers(s, y, s[rows], start, y_mean, y_std,
                                     SparseSettings(max_iter=30, lengthscale_bounds=band))
    ratios = np.asarray(lengthscales_in_spread(fitted, s[rows]))
    assert np.all(ratios >= band[0] * (1 - 1e-9)) and np.all(ratios <= band[1] * (1 + 1e-9)), ratios
    free, _, _ = fit_sparse_hypers(s, y, s[rows], start, y_mean, y_std, SparseSettings(max_iter=30))
    assert np.asarray(lengthscales_in_spread(free, s[rows])).max() > band[1]  # the band binds here


def test_nearly_coinciding_inducing_points_get_a_jitter_that_the_record_keeps(problem):
    """Two inducing points 1e-9 apart make K_ZZ singular in floating point: a jitter is added,
    reported, and reused by a posterior given it (the same α as choosing it again)."""
    s, y, rows, h, y_mean, y_std = problem
    Z = np.vstack([s[rows], s[rows[:1]] + 1e-9])
    _, _, jitter = fit_sparse_hypers(s, y, Z, h, y_mean, y_std, SparseSettings(hypers="subset"))
    assert all(j > 0 for j in jitter)
    fresh = SparseGPPosterior(s, y, Z, h, y_mean, y_std)
    given = SparseGPPosterior(s, y, Z, h, y_mean, y_std, np.asarray(jitter))
    assert torch.equal(fresh.alpha, given.alpha) and fresh.jitter.tolist() == jitter
    query = periodic_targets(10, 15)[0]
    clean = SparseGPPosterior(s, y, s[rows], h, y_mean, y_std)
    np.testing.assert_allclose(given.mean(query), clean.mean(query), rtol=0, atol=1e-4 * y_std.max())


def test_the_gpytorch_reference_refuses_a_sparse_posterior(problem):
    from pipeline.gp.gpytorch_reference import gpytorch_models

    s, y, rows, h, y_mean, y_std = problem
    with pytest.raises(TypeError, match="sparse"):
        gpytorch_models(SparseGPPosterior(s, y, s[rows], h, y_mean, y_std))


def test_restandardising_keeps_the_raw_kernel(problem):
    _, _, _, h, _, y_std = problem
    other = restandardised(h, y_std, 2 * y_std)
    np.testing.assert_allclose(other.outputscale * (2 * y_std) ** 2, h.outputscale * y_std**2, rtol=1e-14)
    assert torch.equal(one_output(other, 1).rbf_lengthscale, h.rbf_lengthscale[1:2])


def test_an_affine_prior_mean_is_refused(problem):
    from pipeline.gp.kernel import KernelHypers

    s, y, rows, _, y_mean, y_std = problem
    hypers, ym, ys, _ = fit_gps(s[rows], y[rows], [0], [1, 2], fit_settings(mean="affine"))
    assert isinstance(hypers, KernelHypers) and hypers.mean is not None
    with pytest.raises(ValueError, match="constant prior mean"):
        SparseGPPosterior(s, y, s[rows], hypers, ym, ys)


def test_the_api_fits_a_sparse_gp_whose_inducing_points_are_its_clustered_rows():
    """pipeline.fit(..., inducing=m): the exact GP on the m rows clustering keeps, then the sparse
    GP on all rows; a non-constant mean or an m out of range is refused."""
    import pipeline

    s, y = periodic_targets(150, 21)
    x = s[:, :2]
    u = s[:, 2:]
    x_next = x + np.column_stack([0.05 * y[:, 0], 0.05 * (y[:, 1] - 3.0)])
    model = pipeline.fit(x, u, x_next, period=0.05, angle_states=["x0"], restarts=1, max_iter=40, inducing=25,
                         sparse_max_iter=10)
    from pipeline.clustering import reduce_transitions
    from pipeline.uncertainty import increment_variance

    meta = model.record.meta
    assert len(model.record.s) == 150 and meta["sparse"]["n_inducing"] == 25
    assert meta["inducing_index"] == reduce_transitions(x, u, x_next, "agglomerative", 25).tolist()
    assert isinstance(model.posterior, SparseGPPosterior)
    # the plan's uncertainty band reads the sparse variance
    np.testing.assert_array_equal(increment_variance(model.record)(x[:5], u[:5]), model.variance(x[:5], u[:5]))
    with pytest.raises(ValueError, match="mean='constant'"):
        pipeline.fit(x, u, x_next, period=0.05, inducing=25, mean="affine")
    with pytest.raises(ValueError, match="inducing"):
        pipeline.fit(x, u, x_next, period=0.05, inducing=0)


def test_a_saved_sparse_model_predicts_the_same(tmp_path):
    import pipeline

    s, y = periodic_targets(100, 22)
    x, u = s[:, :2], s[:, 2:]
    x_next = x + 0.05 * y
    model = pipeline.fit(x, u, x_next, period=0.05, angle_states=["x0"], restarts=1, max_iter=30, inducing=20,
                         sparse_hypers="subset")
    again = pipeline.load_model(model.save(tmp_path / "sparse.parquet"))
    np.testing.assert_array_equal(again.predict(x[:7], u[:7]), model.predict(x[:7], u[:7]))
    np.testing.assert_array_equal(again.variance(x[:7], u[:7]), model.variance(x[:7], u[:7]))
