"""The affine prior mean and the lengthscale bounds of the GP fit.

The posterior and its Jacobian against GPyTorch's own ``LinearMean`` model with autograd; the fit
against GPyTorch's GP with the mean integrated out (kernel k + b² φ·φ'), against the affine
least-squares fit far from a few points and against the constant mean on many; the bounds; old
artifacts (no ``mean`` key) read back as the constant mean; the config keys.
"""

from __future__ import annotations

import math

import gpytorch
import numpy as np
import pytest
import torch

from conftest import central_jacobian, compose_config, fit_settings, gpytorch_kernel, periodic_targets, random_hypers

from pipeline import config as schema
from pipeline.errors import ConfigError
from pipeline.gp.fast import FastMeanJacobian
from pipeline.gp.fit import MEANS, FitSettings, fit_gps
from pipeline.gp.gpytorch_reference import GPyTorchEvaluator
from pipeline.gp.kernel import KernelHypers, lengthscales_in_spread
from pipeline.gp.posterior import GPPosterior

PERIODIC, RBF = [0], [1, 2]
BAND = tuple(schema.ModelConfig().lengthscale_bounds[schema.GPMean.affine])  # the affine mean's default band


def _with_affine_mean(h: KernelHypers, rng, d: int) -> KernelHypers:
    """``h`` with a random affine mean (a slope on every input, periodic ones too: the posterior
    algebra must not rely on the fit's zero columns)."""
    n, p = h.n_out, len(h.periodic_dims)
    mean = {"weight": rng.uniform(-2, 2, (n, d)).tolist(), "sin": rng.uniform(-1, 1, (n, p)).tolist(),
            "cos": rng.uniform(-1, 1, (n, p)).tolist(), "bias": rng.uniform(-1, 1, n).tolist()}
    return KernelHypers.from_dict({**h.to_dict(), "mean": mean})


class _FeatureMean(gpytorch.means.LinearMean):
    """GPyTorch's LinearMean on [s, sin(ω s_P), cos(ω s_P)] (ω per periodic input)."""

    def __init__(self, d, periodic_dims, omega):
        super().__init__(d + 2 * len(periodic_dims))
        self.P, self.omega = list(periodic_dims), omega

    def forward(self, x):
        a = x[..., self.P] * self.omega
        return super().forward(torch.cat([x, torch.sin(a), torch.cos(a)], dim=-1))


class _LinearMeanGP(gpytorch.models.ExactGP):
    def __init__(self, x, y, likelihood, kernel, mean):
        super().__init__(x, y, likelihood)
        self.mean_module = mean
        self.covar_module = kernel

    def forward(self, x):
        return gpytorch.distributions.MultivariateNormal(self.mean_module(x), self.covar_module(x))


def _reference_model(s, y, post: GPPosterior, o: int):
    """Output o as GPyTorch's ExactGP on ỹ = (y − μ)/σ with the mean h̃ = (h − μ)/σ as a LinearMean:
    weights [W, A, B]/σ, bias (b − μ)/σ; the posterior's kernel hypers."""
    h, m = post.hypers, post.hypers.mean
    mu, sd = float(post.y_mean[o]), float(post.y_std[o])
    likelihood = gpytorch.likelihoods.GaussianLikelihood(
        noise_constraint=gpytorch.constraints.GreaterThan(1e-12)).double()
    likelihood.noise = h.noise[o]
    mean = _FeatureMean(s.shape[1], h.periodic_dims, 2 * math.pi / h.period[o]).double()
    with torch.no_grad():
        mean.weights.copy_(torch.cat([m.weight[o], m.sin[o], m.cos[o]])[:, None] / sd)
        mean.bias.copy_(((m.bias[o] - mu) / sd).reshape(1))
    yo = torch.as_tensor((y[:, o] - mu) / sd)
    return _LinearMeanGP(torch.as_tensor(s), yo, likelihood, gpytorch_kernel(h, o), mean).double(), likelihood, yo


def _gpytorch_linear_mean(s, y, post: GPPosterior, query):
    """m, ∂m/∂s (autograd) and the latent variance through GPyTorch's prediction, raw units."""
    q = torch.as_tensor(query).clone().requires_grad_(True)
    means, jacs, variances = [], [], []
    for o in range(post.n_out):
        model, likelihood, _ = _reference_model(s, y, post, o)
        mu, sd = float(post.y_mean[o]), float(post.y_std[o])
        model.eval(); likelihood.eval()
        with gpytorch.settings.fast_pred_var(False), gpytorch.settings.max_cholesky_size(10_000):
            pred = model(q)
            m = mu + sd * pred.mean
            (grad,) = torch.autograd.grad(m.sum(), q)
        means.append(m.detach().numpy())
        jacs.append(grad.numpy())
        variances.append(sd**2 * pred.variance.detach().numpy())
    return np.column_stack(means), np.stack(jacs, 1), np.column_stack(variances)


@pytest.fixture(scope="module")
def moderate_affine():
    """The data under fixed, well-scaled hypers and a random affine mean."""
    s, y = periodic_targets(40, 0)
    rng = np.random.default_rng(30)
    h = _with_affine_mean(random_hypers(rng, 2, PERIODIC, RBF), rng, 3)
    return s, y, GPPosterior(s, y, h, y.mean(0), y.std(0))


@pytest.fixture(scope="module")
def fitted_affine():
    s, y = periodic_targets(40, 0)
    # noise floor 1e-4 (standardised): K well conditioned, so GPyTorch and the closed form agree tightly
    hypers, y_mean, y_std, losses = fit_gps(s, y, PERIODIC, RBF, fit_settings(
        restarts=2, max_iter=100, noise_floor=1e-4, noise_init=1e-3, mean="affine", lengthscale_bounds=BAND))
    return s, y, GPPosterior(s, y, hypers, y_mean, y_std), losses


# --- the posterior with an affine mean: closed form and fast path against GPyTorch ---------------
# Measured max |ours − GPyTorch| / max|GPyTorch|: moderate hypers 9e-14 (mean), 1e-13
# (Jacobian), variance 6e-15 of var(y); fitted (outputscale ~1e4) 4e-11, 3e-11, 8e-12.
# Tolerances: 1e-9, 25-100x the fitted case.
@pytest.mark.parametrize("which", ["moderate_affine", "fitted_affine"])
def test_affine_posterior_and_jacobian_equal_gpytorch_linear_mean(which, request):
    s, y, post, *_ = request.getfixturevalue(which)
    assert post.hypers.mean is not None
    query = np.vstack([periodic_targets(25, 1)[0], s[:5]])
    ref_m, ref_j, ref_v = _gpytorch_linear_mean(s, y, post, query)
    m, j = post.mean_and_jacobian(query)
    m_fast, j_fast = FastMeanJacobian(post)(query)
    assert np.abs(j).max() > 0.1 and np.abs(m - y.mean(0)).max() > 0.1  # not trivial
    for ours_m, ours_j in ((m, j), (post.mean(query), j), (m_fast, j_fast), (FastMeanJacobian(post).mean(query), j_fast)):
        np.testing.assert_allclose(ours_m, ref_m, rtol=0, atol=1e-9 * np.abs(ref_m).max())
        np.testing.assert_allclose(ours_j, ref_j, rtol=0, atol=1e-9 * np.abs(ref_j).max())
    assert np.all(np.abs(post.variance(query) - ref_v) <= 1e-9 * y.var(0))
    # the reference evaluator (targets recovered from α) agrees too
    m_ref2, j_ref2 = GPyTorchEvaluator(post)(query)
    np.testing.assert_allclose(m_ref2, ref_m, rtol=0, atol=1e-9 * np.abs(ref_m).max())
    np.testing.assert_allclose(j_ref2, ref_j, rtol=0, atol=1e-9 * np.abs(ref_j).max())


def test_affine_jacobian_against_finite_differences(moderate_affine):
    _, _, post = moderate_affine
    query = periodic_targets(15, 3)[0]
    _, jac = post.mean_and_jacobian(query)
    np.testing.assert_allclose(jac, central_jacobian(post.mean, query, 1e-5), rtol=1e-5, atol=1e-7 * np.abs(jac).max())
    # the mean's slope is in the Jacobian: the kernel part alone differs from it
    const = GPPosterior(*moderate_affine[:2], KernelHypers.from_dict(
        {k: v for k, v in post.hypers.to_dict().items() if k != "mean"}), post.y_mean, post.y_std)
    assert np.abs(jac - const.mean_and_jacobian(query)[1]).max() > 0.1


class _SumKernelGP(gpytorch.models.ExactGP):
    """Zero mean, kernel k + b² φ(s)·φ(s'): the GP whose affine mean is integrated out."""

    def __init__(self, x, y, likelihood, kernel, features, prior_var):
        super().__init__(x, y, likelihood)
        self.kernel, self.features, self.prior_var = kernel, features, prior_var

    def forward(self, x):
        from linear_operator import to_linear_operator

        phi = self.features(x)
        covar = self.kernel(x) + to_linear_operator(self.prior_var * phi @ phi.T)
        return gpytorch.distributions.MultivariateNormal(torch.zeros(len(x), dtype=x.dtype), covar)


def test_fit_integrates_the_affine_mean_out(fitted_affine):
    """The stored mean is the posterior mean of the weights: GPyTorch's zero-mean GP with kernel
    k + b² φ·φ' (φ = [sin θ, cos θ, (s_R − s̄_R)/σ_R, 1], b = 10) on ỹ has the marginal likelihood
    the fit reports and the posterior mean of GPPosterior (kernel k, stored mean); the mean has
    no slope in the angle, its first harmonic instead, so m is 2π-periodic."""
    s, y, post, losses = fitted_affine
    m = post.hypers.mean
    np.testing.assert_array_equal(m.weight[:, PERIODIC].numpy(), 0.0)
    # the mean carries the targets' trends: 0.8 v and sin θ in output 0; in output 1 it shares
    # −1.5 w with the kernel, which also has cos θ · w to explain (measured −0.65)
    assert m.weight[0, 1] == pytest.approx(0.8, abs=0.2) and m.sin[0, 0] == pytest.approx(1.0, abs=0.3)
    assert m.weight[1, 2] < -0.3
    x, query = torch.as_tensor(s), torch.as_tensor(periodic_targets(20, 9)[0])
    centre, scale = x[:, RBF].mean(0), x[:, RBF].std(0, correction=0)

    def features(q):
        return torch.cat([torch.sin(q[:, PERIODIC]), torch.cos(q[:, PERIODIC]), (q[:, RBF] - centre) / scale,
                          torch.ones(len(q), 1, dtype=q.dtype)], dim=1)

    mu, sd = post.y_mean.numpy(), post.y_std.numpy()
    for o in range(2):
        likelihood = gpytorch.likelihoods.GaussianLikelihood(
            noise_constraint=gpytorch.constraints.GreaterThan(1e-12)).double()
        likelihood.noise = post.hypers.noise[o]
        yo = torch.as_tensor((y[:, o] - mu[o]) / sd[o])
        model = _SumKernelGP(x, yo, likelihood, gpytorch_kernel(post.hypers, o), features, 10.0**2).double()
        model.train(); likelihood.train()
        with torch.no_grad():
            loss = -gpytorch.mlls.ExactMarginalLogLikelihood(likelihood, model)(model(x), yo)
        # measured relative differences 9e-12 (output 0), 2e-8 (output 1: outputscale ~1e4, K
        # poorly conditioned): the fit's fused kernel against GPyTorch's stock one
        assert float(loss) == pytest.approx(losses[o], rel=1e-6)
        model.eval(); likelihood.eval()
        with torch.no_grad(), gpytorch.settings.fast_pred_var(False), gpytorch.settings.max_cholesky_size(10_000):
            ref = mu[o] + sd[o] * model(query).mean.numpy()
        # measured 2e-12, 5e-10 of max |m|
        np.testing.assert_allclose(post.mean(query.numpy())[:, o], ref, rtol=0, atol=1e-8 * np.abs(ref).max())
    q = periodic_targets(6, 8)[0]
    np.testing.assert_allclose(post.mean(q + np.array([2 * np.pi, 0.0, 0.0])), post.mean(q), rtol=0, atol=1e-9)


# --- behaviour of the fit ------------------------------------------------------------------------
def _line(s, y):
    coef = np.linalg.lstsq(np.column_stack([s, np.ones(len(s))]), y, rcond=None)[0]
    return lambda q: np.column_stack([q, np.ones(len(q))]) @ coef


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_few_points_revert_to_the_affine_fit_far_from_the_data(seed):
    """5 points of an affine map with a little curvature in [−1, 1]²: the affine mean takes the
    least-squares slopes, and 100 units away (over 10 fitted lengthscales: k → 0) the GP predicts
    what the least-squares line does, where the constant-mean GP predicts ȳ.

    Measured (seeds 0-2): slopes within 0.03 of the line's; max |GP − line| / max |line − ȳ|
    0.031-0.039 (affine), 1.0 (constant). (At 10 units the fitted ℓ ≈ 7-10 still carries the
    curvature: the affine GP is then 0.07-0.12 of the truth's range off the truth, 0.24-0.29 off
    the line.)
    """
    rng = np.random.default_rng(seed)
    s = rng.uniform(-1, 1, (5, 2))
    y = (2.0 + 1.5 * s[:, 0] - 0.7 * s[:, 1] + 0.1 * s[:, 0] ** 2)[:, None]
    far = 100 * np.array([[0.8, -0.6], [-0.6, 0.8], [0.7, 0.7], [-0.7, -0.7]])
    coef = np.linalg.lstsq(np.column_stack([s, np.ones(len(s))]), y, rcond=None)[0][:, 0]
    line = far @ coef[:2] + coef[2]
    scale = np.abs(line - y.mean()).max()  # how far the line has moved from the data's mean
    off = {}
    for mean in MEANS:
        hypers, y_mean, y_std, _ = fit_gps(s, y, [], [0, 1], fit_settings(
            restarts=5, max_iter=200, mean=mean, lengthscale_bounds=BAND if mean == "affine" else None))
        off[mean] = np.abs(GPPosterior(s, y, hypers, y_mean, y_std).mean(far)[:, 0] - line).max() / scale
        if mean == "affine":
            np.testing.assert_allclose(hypers.mean.weight[0].numpy(), coef[:2], rtol=0, atol=0.1)
    assert off["affine"] < 0.05, off
    assert off["constant"] > 0.9, off


def _held_out_error(mean, bounds, n, seed):
    s, y = periodic_targets(n, seed)
    q, truth = periodic_targets(400, 100 + seed)
    hypers, y_mean, y_std, _ = fit_gps(s, y, PERIODIC, RBF, fit_settings(
        restarts=2, max_iter=150, seed=seed, mean=mean, lengthscale_bounds=bounds))
    pred = GPPosterior(s, y, hypers, y_mean, y_std).mean(q)
    return np.sqrt(((pred - truth) ** 2).mean(0)) / truth.std(0)


@pytest.mark.parametrize("seed", [0, 1])
def test_affine_mean_is_as_accurate_as_the_constant_on_many_points(seed):
    """60 points of the nonlinear targets: held-out RMSE / std as small as the constant mean's.

    Measured (seeds 0-3): both 2e-5 to 1.5e-4 per output; affine / constant 0.6 to 2.3. Bound:
    both < 1e-3 and the ratio < 3. (Not "never worse": at 20 points, seed 0, output 0 — whose
    residual after the mean is the product 0.3 v cos 2θ — the affine mean's error is 0.088
    against 0.022.)
    """
    constant = _held_out_error("constant", None, 60, seed)
    affine = _held_out_error("affine", BAND, 60, seed)
    assert np.all(constant < 1e-3) and np.all(affine < 1e-3), (affine, constant)
    assert np.all(affine < 3 * constant), (affine, constant)


@pytest.mark.parametrize("mean", MEANS)
def test_fitted_lengthscales_stay_in_the_band(mean):
    """Pendulum-like targets drive lengthscales to 20-1000 × the input std unbounded; with the
    band [0.5, 2] every (equivalent) lengthscale ends inside it."""
    rng = np.random.default_rng(5)
    s = rng.uniform([-np.pi, -5.0, -0.6], [np.pi, 5.0, 0.6], (20, 3))
    y = np.column_stack([0.05 * s[:, 1] + 0.02 * np.sin(s[:, 0]), 0.98 * np.sin(s[:, 0]) + 0.8 * s[:, 2]])
    band = (0.5, 2.0)
    free, *_ = fit_gps(s, y, PERIODIC, RBF, fit_settings(restarts=2, max_iter=100, mean=mean))
    bounded, *_ = fit_gps(s, y, PERIODIC, RBF, fit_settings(restarts=2, max_iter=100, mean=mean, lengthscale_bounds=band))
    free_ls, bounded_ls = np.array(lengthscales_in_spread(free, s)), np.array(lengthscales_in_spread(bounded, s))
    assert free_ls.shape == bounded_ls.shape == (2, 3)
    assert np.any((free_ls < band[0]) | (free_ls > band[1])), free_ls  # the band binds
    assert np.all(bounded_ls >= band[0] * (1 - 1e-9)) and np.all(bounded_ls <= band[1] * (1 + 1e-9)), bounded_ls
    # in spread units: ℓ_j / std_j on RBF inputs, p √λ / (2π) / std on the periodic one
    std = s.std(0)
    np.testing.assert_allclose(bounded_ls[:, 1:], bounded.rbf_lengthscale.numpy() / std[1:], rtol=1e-12)
    np.testing.assert_allclose(bounded_ls[:, 0], np.sqrt(bounded.periodic_lengthscale.numpy()[:, 0]) / std[0], rtol=1e-12)


def test_affine_fit_is_the_same_for_any_worker_count():
    s, y = periodic_targets(25, 4)
    one = fit_gps(s, y, PERIODIC, RBF, fit_settings(restarts=2, max_iter=30, seed=3, workers=1, mean="affine",
                                                      lengthscale_bounds=BAND))
    two = fit_gps(s, y, PERIODIC, RBF, fit_settings(restarts=2, max_iter=30, seed=3, workers=2, mean="affine",
                                                      lengthscale_bounds=BAND))
    assert one[0].to_dict() == two[0].to_dict() and one[3] == two[3]


# --- stored hypers: old artifacts, round trips -----------------------------------------------------
def test_old_meta_without_mean_keys_loads_as_the_constant_mean(moderate_affine):
    s, y, affine = moderate_affine
    old = {k: v for k, v in affine.hypers.to_dict().items() if k != "mean"}
    h = KernelHypers.from_dict(old)
    assert h.mean is None
    assert h.to_dict() == old  # a constant-mean dict gains no key (artifacts stay byte-identical)
    post = GPPosterior(s, y, h, y.mean(0), y.std(0))
    q = periodic_targets(10, 7)[0]
    np.testing.assert_array_equal(post.prior_mean(torch.as_tensor(q)).numpy(), y.mean(0))
    far = np.array([[0.0, 1e3, -1e3]])  # k → 0 in the RBF inputs: the mean reverts to μ
    np.testing.assert_allclose(post.mean(far), y.mean(0)[None], rtol=1e-12)
    m, j = FastMeanJacobian(post)(q)
    np.testing.assert_allclose(m, post.mean(q), rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(j, post.mean_and_jacobian(q)[1], rtol=1e-9, atol=1e-11)


def test_affine_hypers_round_trip(moderate_affine):
    h = moderate_affine[2].hypers
    back = KernelHypers.from_dict(h.to_dict())
    for key in ("weight", "sin", "cos", "bias"):
        torch.testing.assert_close(getattr(back.mean, key), getattr(h.mean, key), rtol=0, atol=0)
    assert back.to_dict() == h.to_dict()


def test_fit_settings_refuse_unknown_means_and_empty_bands():
    with pytest.raises(ValueError, match="mean"):
        fit_settings(mean="linear")
    with pytest.raises(ValueError, match="mean_prior_std"):
        fit_settings(mean="affine", mean_prior_std=0.0)
    for band in ((0.0, 1.0), (2.0, 1.0), (1.0, 1.0)):
        with pytest.raises(ValueError, match="lengthscale_bounds"):
            fit_settings(lengthscale_bounds=band)
    assert FitSettings(restarts=1, max_iter=1, noise_floor=1e-8, noise_init=1e-4, period=1.0, seed=0).mean == "constant"


# --- config ---------------------------------------------------------------------------------------
def test_mean_choices_are_the_fits():
    assert set(schema.GPMean) == set(MEANS)


def test_bounds_default_off_for_the_constant_mean_and_on_for_the_affine():
    with compose_config(["stage=fit"]) as cfg:
        schema.check(cfg)
        assert cfg.model.mean == "constant" and schema.lengthscale_bounds(cfg.model) is None
    with compose_config(["stage=fit", "model.mean=affine"]) as cfg:
        schema.check(cfg)
        assert schema.lengthscale_bounds(cfg.model) == (0.1, math.inf)
    with compose_config(["stage=fit", "model.mean=affine", "model.lengthscale_bounds.affine=null"]) as cfg:
        assert schema.lengthscale_bounds(cfg.model) is None
    with compose_config(["stage=fit", "model.lengthscale_bounds.constant=[0.2,50.0]"]) as cfg:
        assert schema.lengthscale_bounds(cfg.model) == (0.2, 50.0)


@pytest.mark.parametrize(("override", "key"), [("model.lengthscale_bounds.affine=[2.0,1.0]", "model.lengthscale_bounds.affine[1]"),
                                                ("model.lengthscale_bounds.affine=[0.0,1.0]", "model.lengthscale_bounds.affine[0]"),
                                                ("model.lengthscale_bounds.constant=[1.0]", "model.lengthscale_bounds.constant")])
def test_a_bad_band_is_one_config_error_naming_its_key(override, key):
    with compose_config(["stage=fit", override]) as cfg:
        with pytest.raises(ConfigError) as err:
            schema.check(cfg)
    assert str(err.value).startswith(f"{key}: "), str(err.value)


@pytest.mark.parametrize("override", ["model.mean=linear", "model.lengthscale_bounds.afine=[0.1,10.0]"])
def test_a_misspelled_mean_fails_composition(override):
    from hydra.errors import HydraException
    from omegaconf.errors import OmegaConfBaseException

    with pytest.raises((HydraException, OmegaConfBaseException)):
        with compose_config(["stage=fit", override]) as cfg:
            schema.check(cfg)


def test_the_affine_mean_gp_is_fitted_by_its_own_band_whatever_model_mean_is():
    """gp_affine reads the affine mean's band even when the paper's GP (model.mean) is constant."""
    with compose_config(["stage=fit"]) as cfg:
        assert cfg.model.affine_mean_gp and schema.lengthscale_bounds(cfg.model, "affine") == (0.1, math.inf)


@pytest.mark.parametrize("system, key", [("pendulum", "system.closed_loop.models"),
                                         ("segway_hw", "system.closed_loop.models")])
def test_gp_affine_without_its_fit_is_one_config_error(system, key):
    with compose_config(["stage=evaluate", f"system={system}", "model.affine_mean_gp=false"]) as cfg:
        with pytest.raises(ConfigError) as err:
            schema.check(cfg)
    assert str(err.value).startswith(f"{key}: gp_affine needs model.affine_mean_gp=true"), str(err.value)
    with compose_config(["stage=evaluate", "system=segway_hw", "model.affine_mean_gp=false",
                         "system.closed_loop.models=[gp,nominal]"]) as cfg:
        with pytest.raises(ConfigError, match="system.robustness.models: gp_affine"):
            schema.check(cfg)
