"""The closed-form GP: kernel and posterior against GPyTorch, Jacobians against FD and autograd."""

from __future__ import annotations

import dataclasses

import gpytorch
import numpy as np
import pytest
import torch
from torch.func import jacrev, vmap

from conftest import central_jacobian, fit_settings, gpytorch_kernel, random_hypers

from pipeline.dynamics import GPDynamics
from pipeline.gp.fit import fit_gps
from pipeline.gp.kernel import KernelHypers, kernel_and_grad, kernel_matrix
from pipeline.gp.posterior import GPPosterior


# Closed form against GPyTorch's ExactGP prediction (Cholesky, float64), as fractions of
# max|y_o| (mean) and var(y_o) (latent variance).  Measured: moderate_gp 5.5e-13 / 1.4e-14;
# the fitted synthetic_gp (outputscale ~1e6, K close to singular) 4.9e-9 / 9.3e-10, where both
# codes round differently.  Tolerances: 10-100× the measured values.
GPYTORCH_TOL = {"moderate_gp": (1e-11, 1e-12), "synthetic_gp": (5e-8, 1e-8)}


# --- kernel ------------------------------------------------------------------------------------
@pytest.mark.parametrize(("periodic_dims", "rbf_dims"), [([0, 1], [2, 3]), ([1], [0, 2]), ([0, 1, 2], [])])
def test_kernel_matrix_equals_gpytorch(periodic_dims, rbf_dims):
    rng = np.random.default_rng(10)
    d = len(periodic_dims) + len(rbf_dims)
    h = random_hypers(rng, 3, periodic_dims, rbf_dims)
    s1 = torch.as_tensor(rng.uniform(-4, 4, (7, d)))
    s2 = torch.as_tensor(rng.uniform(-4, 4, (9, d)))
    K = kernel_matrix(h, s1, s2)
    assert K.shape == (3, 7, 9)
    for o in range(3):
        with torch.no_grad():
            ref = gpytorch_kernel(h, o)(s1, s2).to_dense()
        torch.testing.assert_close(K[o], ref, rtol=1e-12, atol=1e-14)


@pytest.mark.parametrize(("n_out", "rows", "cols", "entries"), [(1, 37, 101, 200), (3, 8, 50, 7), (2, 5, 9, 1),
                                                             (2, 40, 33, 10_000)])
def test_blocked_kernel_matrix_is_kernel_matrix_bit_for_bit(n_out, rows, cols, entries):
    """Blocks of columns (a remainder block, one column per block, a single block) give exactly
    kernel_matrix's numbers: every posterior built with it keeps its bytes whatever the block size."""
    from pipeline.gp.kernel import blocked_kernel_matrix

    rng = np.random.default_rng(12)
    h = random_hypers(rng, n_out, [0], [1, 2, 3])
    s1, s2 = (torch.as_tensor(rng.uniform(-3, 3, (n, 4))) for n in (rows, cols))
    blocked = blocked_kernel_matrix(h, s1, s2, entries=entries)
    assert torch.equal(blocked, kernel_matrix(h, s1, s2))
    # recorded by autograd (the blocks concatenated): the same gradient up to its summation order
    rbf = h.rbf_lengthscale.clone().requires_grad_(True)
    hg = dataclasses.replace(h, rbf_lengthscale=rbf)
    (g_blocked,) = torch.autograd.grad(blocked_kernel_matrix(hg, s1, s2, entries=entries).sum(), rbf)
    (g_whole,) = torch.autograd.grad(kernel_matrix(hg, s1, s2).sum(), rbf)
    torch.testing.assert_close(g_blocked, g_whole, rtol=1e-13, atol=0)


def _fused_and_stock(h, o, x, y, period):
    """The fit's fused kernel model and GPyTorch's stock product, both carrying output o's hypers."""
    from pipeline.gp.fit import _TrainingGP
    from pipeline.gp.gpytorch_reference import StockExactGP

    models = []
    for build in (lambda lik: _TrainingGP(x, y, lik, list(h.periodic_dims), list(h.rbf_dims), period),
                  lambda lik: StockExactGP(x, y, lik, list(h.periodic_dims), list(h.rbf_dims))):
        lik = gpytorch.likelihoods.GaussianLikelihood().double()
        model = build(lik).double()
        with torch.no_grad():
            lik.noise = h.noise[o]
            model.covar_module.outputscale = h.outputscale[o]
            if isinstance(model, StockExactGP):
                if h.periodic_dims:
                    model.periodic.lengthscale = h.periodic_lengthscale[o][None]
                    model.periodic.period_length = torch.full((1, len(h.periodic_dims)), period, dtype=torch.float64)
                if h.rbf_dims:
                    model.rbf.lengthscale = h.rbf_lengthscale[o][None]
            else:
                if h.periodic_dims:
                    model.covar_module.periodic_lengthscale = h.periodic_lengthscale[o]
                if h.rbf_dims:
                    model.covar_module.rbf_lengthscale = h.rbf_lengthscale[o]
        models.append((model, lik))
    return models


@pytest.mark.parametrize(("periodic_dims", "rbf_dims"), [([0], [1, 2]), ([0, 2], [1]), ([], [0, 1, 2]), ([0, 1, 2], [])])
def test_fit_kernel_equals_gpytorch_product_with_its_gradients(periodic_dims, rbf_dims):
    """The fit's one-module kernel: same matrix, marginal likelihood and raw-parameter gradients
    as GPyTorch's ScaleKernel(Periodic * RBF) (period fixed, as in the fit)."""
    rng = np.random.default_rng(21)
    h = random_hypers(rng, 1, periodic_dims, rbf_dims)
    x = torch.as_tensor(rng.uniform(-3, 3, (25, 3)))
    y = torch.as_tensor(np.sin(x[:, 0].numpy()) + 0.3 * x[:, 1].numpy())
    (fused, lik_f), (stock, lik_s) = _fused_and_stock(h, 0, x, y, period=2.5)
    with torch.no_grad():
        torch.testing.assert_close(fused.covar_module(x).to_dense(), stock.covar_module(x).to_dense(),
                                   rtol=1e-12, atol=1e-14)
    losses = []
    for model, lik in ((fused, lik_f), (stock, lik_s)):
        model.train(); lik.train()
        loss = -gpytorch.mlls.ExactMarginalLogLikelihood(lik, model)(model(x), y)
        loss.backward()
        losses.append(float(loss))
    assert losses[0] == pytest.approx(losses[1], rel=1e-12)
    grads = [(fused.covar_module.raw_outputscale.grad, stock.covar_module.raw_outputscale.grad),
             (lik_f.raw_noise.grad, lik_s.raw_noise.grad)]
    if periodic_dims:
        grads.append((fused.covar_module.raw_periodic_lengthscale.grad, stock.periodic.raw_lengthscale.grad))
    if rbf_dims:
        grads.append((fused.covar_module.raw_rbf_lengthscale.grad, stock.rbf.raw_lengthscale.grad))
    for g_fused, g_stock in grads:
        torch.testing.assert_close(g_fused.reshape(-1), g_stock.reshape(-1), rtol=1e-9, atol=1e-12)


def test_kernel_closed_form_by_hand():
    """One entry written out: σ² exp(−2 sin²(πΔ₀/p)/λ − Δ₁²/(2ℓ²))."""
    h = KernelHypers.from_dict({"periodic_dims": [0], "rbf_dims": [1], "outputscale": [1.7],
                                "periodic_lengthscale": [[0.8]], "period": [[2.5]],
                                "rbf_lengthscale": [[1.3]], "noise": [1e-3]})
    s1 = torch.tensor([[0.4, -0.2]], dtype=torch.float64)
    s2 = torch.tensor([[-1.1, 0.9]], dtype=torch.float64)
    expected = 1.7 * np.exp(-2 * np.sin(np.pi * 1.5 / 2.5) ** 2 / 0.8 - 1.1**2 / (2 * 1.3**2))
    assert float(kernel_matrix(h, s1, s2)[0, 0, 0]) == pytest.approx(expected, rel=1e-14)
    # periodic in coordinate 0 with period p
    shifted = s1 + torch.tensor([[2.5, 0.0]], dtype=torch.float64)
    assert float(kernel_matrix(h, shifted, s2)[0, 0, 0]) == pytest.approx(expected, rel=1e-12)


def test_kernel_grad_equals_autograd():
    rng = np.random.default_rng(11)
    h = random_hypers(rng, 2, [0, 2], [1, 3])
    s1 = torch.as_tensor(rng.uniform(-3, 3, (5, 4)))
    s2 = torch.as_tensor(rng.uniform(-3, 3, (6, 4)))
    k, grad = kernel_and_grad(h, s1, s2)
    # ∂k(s, s2_m)/∂s for each query row, by autograd: (Q, n_out, M, d) -> (n_out, Q, M, d)
    auto = vmap(jacrev(lambda s: kernel_matrix(h, s[None], s2)[:, 0, :]))(s1).permute(1, 0, 2, 3)
    torch.testing.assert_close(k, kernel_matrix(h, s1, s2), rtol=0, atol=0)
    torch.testing.assert_close(grad, auto, rtol=1e-12, atol=1e-14)


def test_hypers_dict_round_trip():
    h = random_hypers(np.random.default_rng(12), 2, [0], [1, 2])
    back = KernelHypers.from_dict(h.to_dict())
    for field in ("outputscale", "periodic_lengthscale", "period", "rbf_lengthscale", "noise"):
        torch.testing.assert_close(getattr(back, field), getattr(h, field), rtol=0, atol=0)
    assert back.periodic_dims == (0,) and back.rbf_dims == (1, 2) and back.n_out == 2


# --- a small fitted model on a synthetic periodic function --------------------------------------
def _synthetic(n: int, seed: int):
    """s = [θ, v, w], targets (two outputs) 2π-periodic in θ, smooth in v, w, with a little noise."""
    rng = np.random.default_rng(seed)
    s = rng.uniform([-np.pi, -2.0, -1.0], [np.pi, 2.0, 1.0], (n, 3))
    y = np.column_stack([np.sin(s[:, 0]) + 0.3 * s[:, 1] * np.cos(2 * s[:, 0]),
                         3.0 + np.cos(s[:, 0]) * s[:, 2] - 0.2 * s[:, 1] ** 2])
    return s, y + 1e-3 * rng.standard_normal(y.shape)


@pytest.fixture(scope="module")
def synthetic_gp():
    s, y = _synthetic(40, 0)
    # noise floor 1e-4 (standardised): a well-conditioned K so GPyTorch and the closed form agree tightly
    hypers, y_mean, y_std, _ = fit_gps(s, y, [0], [1, 2], fit_settings(restarts=2, max_iter=100, noise_floor=1e-4,
                                                                      noise_init=1e-3))
    return s, y, GPPosterior(s, y, hypers, y_mean, y_std)


class _ReferenceGP(gpytorch.models.ExactGP):
    def __init__(self, x, y, likelihood, kernel):
        super().__init__(x, y, likelihood)
        self.mean_module = gpytorch.means.ZeroMean()
        self.covar_module = kernel

    def forward(self, x):
        return gpytorch.distributions.MultivariateNormal(self.mean_module(x), self.covar_module(x))


def _gpytorch_predict(s, y, post: GPPosterior, query):
    """Mean and latent variance in raw units from GPyTorch's own ExactGP prediction (float64, eval)."""
    h = post.hypers
    x = torch.as_tensor(s)
    means, variances = [], []
    for o in range(h.n_out):
        yo = torch.as_tensor((y[:, o] - post.y_mean[o].item()) / post.y_std[o].item())
        likelihood = gpytorch.likelihoods.GaussianLikelihood(
            noise_constraint=gpytorch.constraints.GreaterThan(1e-12)).double()
        likelihood.noise = h.noise[o]
        model = _ReferenceGP(x, yo, likelihood, gpytorch_kernel(h, o)).double()
        model.eval(); likelihood.eval()
        with torch.no_grad(), gpytorch.settings.fast_pred_var(False), gpytorch.settings.max_cholesky_size(10_000):
            pred = model(torch.as_tensor(query))
            means.append(post.y_mean[o].item() + post.y_std[o].item() * pred.mean.numpy())
            variances.append(post.y_std[o].item() ** 2 * pred.variance.numpy())
    return np.column_stack(means), np.column_stack(variances)


@pytest.fixture(scope="module")
def moderate_gp():
    """The synthetic data under fixed, moderate hypers: a well-conditioned posterior.

    The fitted models drive outputscale to ~1e6 on smooth data, so m(s) = Σ k α sums terms
    of ~1e7 to O(1) and carries ~1e-8 rounding noise; central differences at h = 1e-5 then
    see ~1e-3 noise.  Finite-difference checks therefore use this well-scaled posterior.
    """
    s, y = _synthetic(40, 0)
    h = random_hypers(np.random.default_rng(20), 2, [0], [1, 2])
    return s, y, GPPosterior(s, y, h, y.mean(0), y.std(0))


@pytest.mark.parametrize("which", ["synthetic_gp", "moderate_gp"])
def test_posterior_mean_equals_gpytorch(which, request):
    s, y, post = request.getfixturevalue(which)
    query = np.vstack([_synthetic(25, 1)[0], s[:5]])
    ref_mean, ref_var = _gpytorch_predict(s, y, post, query)
    mean, var = post.mean(query), post.variance(query)
    mean_tol, var_tol = GPYTORCH_TOL[which]
    assert np.abs(mean - y.mean(0)).max() > 0.1 and var.max() > 1e-3 * y.var(0).min()  # not trivial
    for o in range(2):
        np.testing.assert_allclose(mean[:, o], ref_mean[:, o], rtol=0, atol=mean_tol * np.abs(y[:, o]).max())
        np.testing.assert_allclose(var[:, o], ref_var[:, o], rtol=0, atol=var_tol * y[:, o].var())


def test_posterior_fits_the_synthetic_function(synthetic_gp):
    """Not only equal to GPyTorch: the fit itself is good (guards against both being wrong)."""
    s, y, post = synthetic_gp
    np.testing.assert_allclose(post.mean(s), y, rtol=0, atol=0.02)
    query, truth = _synthetic(200, 2)
    err = np.abs(post.mean(query) - truth).max(0)
    assert np.all(err < 0.2), err


def test_mean_and_jacobian_against_finite_differences(moderate_gp):
    _, _, post = moderate_gp
    query = _synthetic(15, 3)[0]
    m, jac = post.mean_and_jacobian(query)
    np.testing.assert_allclose(m, post.mean(query), rtol=1e-13, atol=1e-13)
    fd = central_jacobian(post.mean, query, 1e-5)
    assert jac.shape == (15, 2, 3)
    # measured: max |J − FD| = 6e-8 (max relative 2e-7, on the smallest entries)
    np.testing.assert_allclose(jac, fd, rtol=1e-5, atol=1e-7 * np.abs(jac).max())


def test_mean_and_jacobian_against_autograd(synthetic_gp):
    _, _, post = synthetic_gp
    query = _synthetic(15, 4)[0]
    _, jac = post.mean_and_jacobian(query)
    st = torch.as_tensor(query)
    auto = vmap(jacrev(lambda q: post.mean_torch(q[None])[0]))(st).numpy()
    # measured max |closed form − autograd| / max|J| = 7.8e-12 (same maths, different rounding)
    tol = 1e-9 * np.abs(jac).max()
    np.testing.assert_allclose(jac, auto, rtol=0, atol=tol)
    # and by plain backward on the summed output o (∂Σ_q m_o(s_q)/∂s_q = ∂m_o/∂s row-wise)
    for o in range(2):
        q = st.clone().requires_grad_(True)
        post.mean_torch(q)[:, o].sum().backward()
        np.testing.assert_allclose(jac[:, o, :], q.grad.numpy(), rtol=0, atol=tol)


def test_posterior_interpolates_with_small_noise():
    """α = (K + σ²I)⁻¹ỹ: with σ² → tiny the mean reproduces the training targets."""
    rng = np.random.default_rng(13)
    s = rng.uniform(-3, 3, (12, 2))
    y = np.column_stack([np.sin(s[:, 0]) * s[:, 1]])
    h = random_hypers(rng, 1, [0], [1])
    h = KernelHypers.from_dict({**h.to_dict(), "noise": [1e-10]})
    post = GPPosterior(s, y, h, y.mean(0), y.std(0))
    np.testing.assert_allclose(post.mean(s), y, rtol=0, atol=1e-5)
    # and α solves the system built independently
    K = kernel_matrix(h, torch.as_tensor(s), torch.as_tensor(s))[0].numpy() + 1e-10 * np.eye(12)
    alpha = np.linalg.solve(K, (y[:, 0] - y.mean()) / y.std())
    np.testing.assert_allclose(post.alpha[0].numpy(), alpha, rtol=1e-6, atol=1e-6 * np.abs(alpha).max())


# --- GPDynamics ----------------------------------------------------------------------------------
def test_gp_dynamics_affine_phase(pendulum_gp):
    """s = [θ, θ̇]: A = I + ∂m/∂x, B = 0 (u not a GP input), A x̄ + B ū + C = predict(x̄, ū)."""
    dyn, post = pendulum_gp.dynamics, pendulum_gp.posterior
    rng = np.random.default_rng(14)
    x = rng.uniform([-np.pi, -4], [np.pi, 4], (8, 2))
    u = rng.uniform(-0.5, 0.5, (8, 1))
    A, B, C = dyn.affine(x, u)
    _, jac = post.mean_and_jacobian(x)
    # GPDynamics evaluates through the product expansion of pipeline/gp/fast.py: equal to the
    # direct closed form up to rounding (measured 9e-14), hence 1e-10 relative, not exact.
    np.testing.assert_allclose(A, np.eye(2)[None] + jac, rtol=1e-10, atol=1e-12)
    np.testing.assert_array_equal(B, 0.0)
    np.testing.assert_allclose(np.einsum("nij,nj->ni", A, x) + np.einsum("nij,nj->ni", B, u) + C,
                               dyn.predict(x, u), rtol=0, atol=1e-12)
    # This fitted posterior (outputscale ~1e6, α large and alternating) carries ~1e-8 of
    # rounding in m; the expansion and the direct form differ by that much (measured 7.4e-8).
    np.testing.assert_allclose(dyn.predict(x, u), x + post.mean(x), rtol=0, atol=1e-6)
    # A against central differences of predict; h = 1e-3 because this fitted posterior
    # (outputscale ~1e6) carries ~1e-8 rounding noise in m (see moderate_gp)
    A_fd = central_jacobian(lambda xx: dyn.predict(xx, u), x, 1e-3)
    np.testing.assert_allclose(A, A_fd, rtol=0, atol=1e-4)


def test_gp_dynamics_zero_columns_for_unused_coordinates():
    """s = [θ, u] (θ̇ left out): the θ̇ column of A is exactly the identity's, B from ∂m/∂u."""
    rng = np.random.default_rng(15)
    s = rng.uniform([-np.pi, -1.0], [np.pi, 1.0], (20, 2))
    y = np.column_stack([0.1 * np.sin(s[:, 0]) + s[:, 1], np.cos(s[:, 0]) * s[:, 1]])
    h = random_hypers(rng, 2, [0], [1])
    post = GPPosterior(s, y, h, y.mean(0), y.std(0))
    dyn = GPDynamics(post, [0, 2], nx=2, nu=1, period=0.05)
    x = rng.uniform([-np.pi, -4], [np.pi, 4], (6, 2))
    u = rng.uniform(-1, 1, (6, 1))
    A, B, C = dyn.affine(x, u)
    _, jac = post.mean_and_jacobian(np.column_stack([x[:, 0], u[:, 0]]))
    np.testing.assert_array_equal(A[:, :, 1], np.broadcast_to([0.0, 1.0], (6, 2)))  # I's column, no GP part
    np.testing.assert_allclose(A[:, :, 0], np.eye(2)[:, 0] + jac[:, :, 0], rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(B[:, :, 0], jac[:, :, 1], rtol=1e-10, atol=1e-12)
    assert np.abs(B).max() > 0.1
    np.testing.assert_allclose(np.einsum("nij,nj->ni", A, x) + np.einsum("nij,nj->ni", B, u) + C,
                               dyn.predict(x, u), rtol=0, atol=1e-12)
    B_fd = central_jacobian(lambda uu: dyn.predict(x, uu), u, 1e-5)
    np.testing.assert_allclose(B, B_fd, rtol=1e-5, atol=1e-7)
    _, jac_full = dyn.increment_and_jacobian(x, u)
    np.testing.assert_array_equal(jac_full[:, :, 1], 0.0)


def test_gp_dynamics_checks_output_count(pendulum_gp):
    with pytest.raises(ValueError, match="outputs"):
        GPDynamics(pendulum_gp.posterior, [0, 1], nx=3, nu=1, period=0.01)


# --- fit ----------------------------------------------------------------------------------------
@pytest.mark.parametrize("engine", ["closed_form", "gpytorch"])
def test_fit_gps_is_deterministic_for_a_seed(engine):
    s, y = _synthetic(30, 5)
    settings = fit_settings(restarts=3, max_iter=40, seed=7, engine=engine)
    first = fit_gps(s, y, [0], [1, 2], settings)
    second = fit_gps(s, y, [0], [1, 2], settings)
    assert first[0].to_dict() == second[0].to_dict()
    assert first[3] == second[3]
    np.testing.assert_array_equal(first[1], second[1])
    np.testing.assert_array_equal(first[2], second[2])
    np.testing.assert_allclose(first[1], y.mean(0), rtol=0, atol=0)
    np.testing.assert_allclose(first[2], y.std(0), rtol=0, atol=0)
    # the period is fixed, not learnt
    np.testing.assert_array_equal(first[0].period.numpy(), 2 * np.pi)
    # a different seed draws different restarts; restart 0 starts at the data's spread for any seed
    from pipeline.gp.fit import _initial_lengthscales

    spread = np.array([1.0, 2.0, 3.0])
    starts = {seed: _initial_lengthscales(spread, [0], [1, 2], fit_settings(restarts=3, seed=seed),
                                          np.random.default_rng([seed, 0])) for seed in (7, 8)}
    for (per7, rbf7), (per8, rbf8) in zip(starts[7][1:], starts[8][1:]):
        assert not np.allclose(per7, per8) and not np.allclose(rbf7, rbf8)
    np.testing.assert_array_equal(starts[7][0][0], [1.0])
    np.testing.assert_array_equal(starts[7][0][1], spread[[1, 2]])
    np.testing.assert_array_equal(starts[8][0][1], spread[[1, 2]])


@pytest.mark.parametrize("engine", ["closed_form", "gpytorch"])
def test_fit_gps_is_the_same_for_any_worker_count(engine):
    """The (output, restart) fits run in forked workers: the result must not depend on how many."""
    s, y = _synthetic(30, 5)
    y = np.column_stack([y, np.sin(s[:, 0]) * s[:, 1]])  # two outputs, so tasks interleave
    one = fit_gps(s, y, [0], [1, 2], fit_settings(restarts=3, max_iter=30, seed=3, workers=1, engine=engine))
    two = fit_gps(s, y, [0], [1, 2], fit_settings(restarts=3, max_iter=30, seed=3, workers=2, engine=engine))
    assert one[0].to_dict() == two[0].to_dict()
    assert one[3] == two[3]


@pytest.mark.parametrize("floor", [1e-3, 1e-8])
def test_fit_gps_respects_noise_floor(floor):
    """Noise-free smooth targets drive the noise to its floor; it must not go below.

    GPyTorch stores the GreaterThan bound as a float32 tensor, so 1e-8 comes back as
    9.99999993922529e-09 (relative rounding 6e-9): allowed by the 1e-6 relative slack.
    """
    rng = np.random.default_rng(16)
    s = rng.uniform([-np.pi, -1.0], [np.pi, 1.0], (30, 2))
    y = np.column_stack([np.sin(s[:, 0]) + s[:, 1], np.cos(s[:, 0]) * s[:, 1]])
    hypers, *_ = fit_gps(s, y, [0], [1], fit_settings(restarts=1, max_iter=60, noise_floor=floor,
                                                      noise_init=max(1e-2, 10 * floor)))
    noise = hypers.noise.numpy()
    assert np.all(noise >= floor * (1 - 1e-6)), noise
    assert np.all(noise < 2 * floor), noise  # the floor binds on noise-free data
