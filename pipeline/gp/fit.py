"""GPyTorch hyperparameter fit: one exact GP per output, several restarts, best marginal likelihood.

Per output o the model is ỹ_o ~ GP(h̃_o, σ² Periodic_P · RBF_R) + N(0, σ_n²) on standardised
targets ỹ = (y − μ)/σ, float64, noise bounded below by ``noise_floor``, period fixed; the
kernel is :class:`pipeline.gp.gpytorch_kernel.PeriodicRBFKernel` (GPyTorch's product of
kernels, in one module).

The prior mean h̃ is zero (``mean="constant"``: the constant μ in raw units) or, with
``mean="affine"``, h̃ = β · φ(s) on the features φ of :mod:`pipeline.gp.gpytorch_mean` (affine in
the non-angle inputs, a first harmonic in the angles) with β ~ N(0, b² I), b =
``mean_prior_std``. β is integrated out: the kernel hyperparameters maximise the marginal
likelihood of the zero-mean GP with kernel k + b² φ·φ' (R&W eq. 2.39), and the stored mean is
β's posterior mean β̄ (R&W eq. 2.41), in raw units as :class:`pipeline.gp.kernel.AffineMeanHypers`;
the posterior mean of GP(β̄ · φ, k) is exactly that of the summed kernel. (Learning β as a
plain parameter — GPyTorch's LinearMean under ExactMarginalLogLikelihood — was measured to
overfit: at 12 pendulum points it explains the targets by the mean plus noise, outputscale → 0,
with 6-9x the held-out error of the constant mean; integrating β out charges its Occam factor.)

With ``mean="least_squares"`` the prior mean is not learnt with the kernel: it is the affine
least-squares baseline's line, h(s) = W s + b by ridge least squares on the same (s, y)
(:func:`pipeline.linear_model.fit_affine`, ridge ``affine_ridge``: the closed loops' ``affine``
model), with the first harmonic in place of the slope for an angle the data wrap around
(:mod:`pipeline.gp.least_squares_mean`), held fixed; the kernel is fitted, as for the constant
mean, on the residuals y − h(s) (standardised by their own mean and std). The GP corrects the
line where the data show it wrong and is the line itself far from the data; with few points the
line fits them almost exactly, the residuals are small and so is the correction.

``lengthscale_bounds`` = (lo, hi) confines every lengthscale to [lo, hi] × that input's
training std (periodic inputs through their equivalent ℓ = p √λ / (2π)), by GPyTorch's
``Interval`` (``GreaterThan`` where hi = inf); None leaves them only positive.

Each restart draws initial lengthscales log-uniformly around the data's spread (clipped into
the bounds) and runs L-BFGS on the negative exact marginal log likelihood (per data point); a
restart whose line search steps into NaN keeps its best finite iterate.

The (output, restart) fits are independent: their initial values are drawn first, in a fixed
order, and the fits then run in ``workers`` forked processes (one torch thread each), so the
result is the same, bit for bit, for any worker count (:func:`pipeline.parallel.forked_map`; a
worker dies with the process that started it). ``engine`` picks how each fit runs: by default
(``closed_form``) torch's L-BFGS on the closed-form objective of :mod:`pipeline.gp.fit_closed_form`
(the same optimiser, 2-4x faster); ``gpytorch`` the same L-BFGS on GPyTorch's model and
ExactMarginalLogLikelihood (the reference, described above); ``batched`` every (output, restart)
fit as one vectorised problem in this process (:mod:`pipeline.gp.fit_batched`: faster again, but
its line search stops earlier on flat likelihoods).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import gpytorch
import numpy as np
import torch

from pipeline.errors import PipelineError
from pipeline.gp.gpytorch_kernel import PeriodicRBFKernel
from pipeline.gp.gpytorch_mean import AffineFeatures, AffineMeanKernel
from pipeline.gp.kernel import KernelHypers, input_spread
from pipeline.gp.least_squares_mean import fit_least_squares_mean
from pipeline.gp.lengthscale_prior import lengthscale_prior_of
from pipeline.parallel import forked_map

MEANS = ("constant", "affine", "least_squares")  # FitSettings.mean; pipeline.config.GPMean (tests/test_gp_mean.py ties them)
ENGINES = ("closed_form", "gpytorch", "batched")  # FitSettings.engine; pipeline.config.FitEngine


@dataclass(frozen=True)
class FitSettings:
    restarts: int
    max_iter: int
    noise_floor: float
    noise_init: float
    period: float
    seed: int
    init_log_range: float = 1.5  # initial lengthscales: spread · exp(U(−r, r))
    workers: int = 1  # processes for the independent (output, restart) fits
    mean: str = "constant"  # prior mean: "constant" (zero on ỹ) | "affine" (β · φ(s), β integrated out) | "least_squares"
    lengthscale_bounds: tuple[float, float] | None = None  # × each input's training std; None: unbounded
    # (median × each input's training std, ln-std) of a log-normal prior on every lengthscale
    # (pipeline.gp.lengthscale_prior: a MAP fit); None: none (ML-II)
    lengthscale_prior: tuple[float, float] | None = None
    # b: the affine mean's weights ~ N(0, b² I) on standardised features and targets. Measured on
    # the pendulum (n = 4..12): b = 10 and 100 alike, b = 1 worse (the slope is shrunk); b² scales
    # the Φ Φᵀ term of the fit's covariance, so 10 keeps it 100x better conditioned than 100.
    mean_prior_std: float = 10.0
    affine_ridge: float = 1e-6  # the least_squares mean's ridge (pipeline.linear_model.fit_affine)
    # how each (output, restart) fit runs (ENGINES): "closed_form" (torch's L-BFGS algorithm on
    # numpy, on the closed-form objective, pipeline.gp.fit_closed_form), "gpytorch" (the same L-BFGS on GPyTorch's
    # model: the reference), both one task per restart in ``workers`` processes; "batched" (every
    # task as one vectorised BFGS in this process, pipeline.gp.fit_batched)
    engine: str = "closed_form"
    progress: str | None = None  # the label of a bar over the (output, restart) fits (on a terminal only)

    def __post_init__(self):
        if self.engine not in ENGINES:
            raise ValueError(f"FitSettings.engine: {self.engine!r} is not one of {ENGINES}")
        if self.mean not in MEANS:
            raise ValueError(f"FitSettings.mean: {self.mean!r} is not one of {MEANS}")
        if not self.mean_prior_std > 0:
            raise ValueError(f"FitSettings.mean_prior_std: need > 0, got {self.mean_prior_std}")
        if self.lengthscale_prior is not None and not all(v > 0 for v in self.lengthscale_prior):
            raise ValueError(f"FitSettings.lengthscale_prior: need (median > 0, log_std > 0), got {self.lengthscale_prior}")
        if self.lengthscale_bounds is not None:
            lo, hi = self.lengthscale_bounds
            if not 0 < lo < hi:
                raise ValueError(f"FitSettings.lengthscale_bounds: need 0 < lo < hi (hi may be inf), got {lo}, {hi}")


@dataclass(frozen=True)
class _Band:
    """Absolute bounds of one fit: periodic λ (|P|,) and RBF ℓ (|R|,), each (lo, hi); None: positive."""

    periodic: tuple[np.ndarray, np.ndarray] | None
    rbf: tuple[np.ndarray, np.ndarray] | None


def _band(inputs: np.ndarray, periodic_dims, rbf_dims, settings: FitSettings) -> _Band:
    """The band of ``settings.lengthscale_bounds`` on these inputs (:func:`lengthscale_band`)."""
    return lengthscale_band(inputs, periodic_dims, rbf_dims, settings.lengthscale_bounds, settings.period)


def lengthscale_band(inputs: np.ndarray, periodic_dims, rbf_dims, bounds: tuple[float, float] | None,
                     period: float) -> _Band:
    """[lo, hi] × std_i as λ bounds (from ℓ = p √λ / (2π)) and ℓ bounds; unbounded if ``bounds`` is None."""
    if bounds is None:
        return _Band(None, None)
    std = input_spread(inputs).numpy()
    lo, hi = bounds
    per = rbf = None
    if periodic_dims:
        unit = (2 * math.pi * std[list(periodic_dims)] / period) ** 2  # λ per (ℓ/std)²
        per = (lo**2 * unit, hi**2 * unit)
    if rbf_dims:
        rbf = (lo * std[list(rbf_dims)], hi * std[list(rbf_dims)])
    return _Band(per, rbf)


def _interval(bounds: tuple[np.ndarray, np.ndarray] | None):
    """GPyTorch's Interval (GreaterThan where hi = inf) on exact float64 bounds (its constructor
    rounds them to float32)."""
    if bounds is None:
        return None
    lo, hi = (torch.as_tensor(b, dtype=torch.float64) for b in bounds)
    if torch.isinf(hi).all():
        constraint = gpytorch.constraints.GreaterThan(lo)
    else:
        constraint = gpytorch.constraints.Interval(lo, hi)
    constraint.lower_bound, constraint.upper_bound = lo, hi
    return constraint


def _inside(value: np.ndarray | None, bounds: tuple[np.ndarray, np.ndarray] | None):
    """A start clipped into the open band (a start on a bound maps to an infinite raw value)."""
    if value is None or bounds is None:
        return value
    lo, hi = bounds
    return np.clip(value, lo * (1 + 1e-6), hi * (1 - 1e-6))


class _TrainingGP(gpytorch.models.ExactGP):
    """Zero mean, the fused product kernel of :mod:`pipeline.gp.gpytorch_kernel`; with
    ``affine`` (an :class:`AffineMeanKernel`) the integrated affine mean's covariance added."""

    def __init__(self, x, y, likelihood, periodic_dims, rbf_dims, period: float,
                 band: _Band = _Band(None, None), affine: AffineMeanKernel | None = None):
        super().__init__(x, y, likelihood)
        self.mean_module = gpytorch.means.ZeroMean()
        self.covar_module = PeriodicRBFKernel(periodic_dims, rbf_dims, period, _interval(band.periodic),
                                              _interval(band.rbf))
        self.affine = affine

    def forward(self, x):
        covar = self.covar_module(x)
        if self.affine is not None:
            covar = covar + self.affine(x)
        return gpytorch.distributions.MultivariateNormal(self.mean_module(x), covar)

    def affine_weights(self, x: torch.Tensor, y: torch.Tensor) -> torch.Tensor:
        """β̄ = (I/b² + Φᵀ K⁻¹ Φ)⁻¹ Φᵀ K⁻¹ y (F,), K = k(x, x) + σ_n² I without the affine part."""
        K = self.covar_module(x).to_dense() + self.likelihood.noise.reshape(()) * torch.eye(len(x), dtype=x.dtype)
        L = torch.linalg.cholesky(K)
        phi = self.affine.features(x)
        solved = torch.cholesky_solve(torch.cat([phi, y[:, None]], dim=1), L)  # K⁻¹ [Φ, y]
        A = phi.T @ solved[:, :-1] + torch.eye(phi.shape[1], dtype=x.dtype) / self.affine.prior_var
        return torch.linalg.solve(A, phi.T @ solved[:, -1])


def _initial_lengthscales(spread: np.ndarray, periodic_dims, rbf_dims, settings: FitSettings,
                          rng: np.random.Generator) -> list[tuple[np.ndarray | None, np.ndarray | None]]:
    """Per restart: (periodic λ, RBF ℓ) starts; restart 0 at λ = 1, ℓ = spread, the others jittered."""
    starts = []
    r = settings.init_log_range
    for restart in range(settings.restarts):
        jitter = 0.0 if restart == 0 else 1.0
        per = np.exp(jitter * rng.uniform(-r, r, len(periodic_dims))) if periodic_dims else None
        rbf = spread[list(rbf_dims)] * np.exp(jitter * rng.uniform(-r, r, len(rbf_dims))) if rbf_dims else None
        starts.append((per, rbf))
    return starts


def _affine_kernel(x: torch.Tensor, periodic_dims, rbf_dims, settings: FitSettings) -> AffineMeanKernel | None:
    """The integrated affine mean's kernel on features centred and scaled by the training inputs."""
    if settings.mean != "affine":
        return None
    R = list(rbf_dims)
    features = AffineFeatures(periodic_dims, rbf_dims, settings.period, x[:, R].mean(0), input_spread(x[:, R]))
    return AffineMeanKernel(features, settings.mean_prior_std)


LBFGS_OPTIONS = dict(tolerance_grad=1e-9, tolerance_change=1e-12, history_size=50)  # every fit's L-BFGS


def lbfgs(params, max_iter: int) -> torch.optim.LBFGS:
    """The optimiser of the GPyTorch reference fit (:func:`_fit_restart`): torch's L-BFGS,
    strong-Wolfe line search, history 50, ``max_iter`` iterations, stopping at max |gradient| ≤
    1e-9 or a loss or step change < 1e-12. The other fits run the same algorithm on numpy
    (:func:`lbfgs_best_iterate`)."""
    return torch.optim.LBFGS(params, lr=1.0, max_iter=max_iter, line_search_fn="strong_wolfe", **LBFGS_OPTIONS)


class NotFinite(RuntimeError):
    """An objective left its finite region (K not positive definite: GPyTorch raises NotPSDError)."""


def lbfgs_best_iterate(theta0: np.ndarray, evaluate, max_iter: int, stops=(RuntimeError, ValueError)):
    """:func:`lbfgs`'s algorithm (:func:`pipeline.gp.lbfgs.minimise`, the same options) from θ0 on
    ``evaluate(θ) -> (loss, ∂loss/∂θ)`` (numpy θ): the best finite iterate (None if no evaluation
    was finite) and its loss. An evaluation that is not finite raises :class:`NotFinite`; that, or
    any of ``stops``, ends the run, as the reference's NotPSDError does."""
    from pipeline.gp.lbfgs import minimise

    best = {"loss": math.inf, "theta": None}

    def objective(theta):
        loss, grad = evaluate(theta)
        value = float(loss)
        if not math.isfinite(value):
            raise NotFinite
        if value < best["loss"]:
            best.update(loss=value, theta=theta.copy())
        return value, np.array(grad, dtype=np.float64)  # a copy: the optimiser keeps past gradients

    try:
        minimise(objective, np.asarray(theta0, dtype=np.float64), max_iter, **LBFGS_OPTIONS)
    except (NotFinite, *stops):
        pass
    return best["theta"], best["loss"]


def _fit_restart(x: torch.Tensor, y: torch.Tensor, periodic_dims, rbf_dims, settings: FitSettings,
                 start: tuple[np.ndarray | None, np.ndarray | None], band: _Band = _Band(None, None)
                 ) -> tuple[dict, float] | None:
    """One L-BFGS run from ``start``: (hyperparameters, loss) at its best finite iterate, or None."""
    likelihood = gpytorch.likelihoods.GaussianLikelihood(
        noise_constraint=gpytorch.constraints.GreaterThan(
            torch.tensor(settings.noise_floor, dtype=torch.float64)))  # float64: no rounding below
    model = _TrainingGP(x, y, likelihood, periodic_dims, rbf_dims, settings.period, band,
                        _affine_kernel(x, periodic_dims, rbf_dims, settings)).double()
    kernel = model.covar_module
    with torch.no_grad():
        likelihood.noise = max(settings.noise_init, 2 * settings.noise_floor)
        kernel.outputscale = 1.0
        if periodic_dims:
            kernel.periodic_lengthscale = _inside(start[0], band.periodic)
        if rbf_dims:
            kernel.rbf_lengthscale = _inside(start[1], band.rbf)
    params = [p for p in model.parameters() if p.requires_grad]
    optimizer = lbfgs(params, settings.max_iter)
    prior = lengthscale_prior_of(x, periodic_dims, rbf_dims, settings)
    mll = gpytorch.mlls.ExactMarginalLogLikelihood(likelihood, model)
    model.train(); likelihood.train()

    best_seen = {"loss": math.inf, "params": None}

    def closure():
        optimizer.zero_grad()
        loss = -mll(model(x), y)
        if prior is not None:
            loss = loss + prior.value_torch(kernel.periodic_lengthscale.reshape(1, -1) if periodic_dims else None,
                                            kernel.rbf_lengthscale.reshape(1, -1) if rbf_dims else None).sum()
        loss.backward()
        value = float(loss.detach())
        if math.isfinite(value) and value < best_seen["loss"]:  # the best iterate so far
            best_seen.update(loss=value, params=[p.detach().clone() for p in params])
        return loss

    try:
        with gpytorch.settings.cholesky_jitter(float_value=1e-6, double_value=1e-10):
            optimizer.step(closure)
    except (RuntimeError, ValueError, gpytorch.utils.errors.NotPSDError):
        pass  # the line search stepped into NaN parameters: fall back to the best iterate
    if best_seen["params"] is None:
        return None  # not one finite evaluation: the restart is dropped
    with torch.no_grad():
        for p, value in zip(params, best_seen["params"]):
            p.copy_(value)
    hypers = _read_hypers(model, likelihood)
    if model.affine is not None:
        try:
            with torch.no_grad():
                hypers["mean"] = model.affine.features.raw(model.affine_weights(x, y), x.shape[1])
        except RuntimeError:  # K not positive definite at this iterate: the restart is dropped
            return None
    return hypers, best_seen["loss"]


def _run_task(task):
    """A worker's job: one restart of one output (torch pinned to one thread, seeded per output)."""
    output, x, y, periodic_dims, rbf_dims, settings, start, band = task
    torch.set_num_threads(1)
    torch.manual_seed(settings.seed * 1000 + output)
    if settings.engine == "closed_form":
        from pipeline.gp.fit_closed_form import fit_restart_closed_form

        return fit_restart_closed_form(x, y, periodic_dims, rbf_dims, settings, start, band,
                                       _affine_kernel(x, periodic_dims, rbf_dims, settings))
    return _fit_restart(x, y, periodic_dims, rbf_dims, settings, start, band)


def _read_hypers(model: _TrainingGP, likelihood) -> dict:
    kernel = model.covar_module
    with torch.no_grad():
        out = {
            "outputscale": float(kernel.outputscale),
            "noise": float(likelihood.noise.reshape(-1)[0]),
            "periodic_lengthscale": [], "period": [], "rbf_lengthscale": [],
        }
        if kernel.periodic_dims:
            out["periodic_lengthscale"] = kernel.periodic_lengthscale.reshape(-1).tolist()
            out["period"] = [kernel.period] * len(kernel.periodic_dims)
        if kernel.rbf_dims:
            out["rbf_lengthscale"] = kernel.rbf_lengthscale.reshape(-1).tolist()
    return out


def target_standardisation(y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The fit's target scaling: each column's mean and std (1 where a column is constant)."""
    y_std = y.std(0)
    return y.mean(0), np.where(y_std > 0, y_std, 1.0)


def fit_gps(inputs: np.ndarray, targets: np.ndarray, periodic_dims: list[int], rbf_dims: list[int],
            settings: FitSettings):
    """Fit one GP per column of ``targets`` (M, n_out) on ``inputs`` (M, d).

    Returns (KernelHypers, y_mean (n_out,), y_std (n_out,), per-output negative MLL list); with
    ``settings.mean`` "affine" or "least_squares" the hypers carry the prior mean in raw units
    (least_squares: y_mean and y_std standardise the residuals of the line).
    """
    if settings.mean == "least_squares":
        return _fit_on_least_squares_residuals(inputs, targets, periodic_dims, rbf_dims, settings)
    x = torch.as_tensor(np.asarray(inputs, dtype=np.float64))
    y_all = np.asarray(targets, dtype=np.float64)
    y_mean, y_std = target_standardisation(y_all)
    spread = (x.max(0).values - x.min(0).values).clamp_min(1e-3).numpy()
    band = _band(x.numpy(), periodic_dims, rbf_dims, settings)
    tasks = []
    for o in range(y_all.shape[1]):
        y = torch.as_tensor((y_all[:, o] - y_mean[o]) / y_std[o])
        starts = _initial_lengthscales(spread, periodic_dims, rbf_dims, settings, np.random.default_rng([settings.seed, o]))
        tasks += [(o, x, y, list(periodic_dims), list(rbf_dims), settings, start, band) for start in starts]
    if settings.engine == "batched":
        from pipeline.gp.fit_batched import fit_batched

        per_output = [[t for t in tasks if t[0] == o] for o in range(y_all.shape[1])]
        results = fit_batched(x, [ts[0][2] for ts in per_output], list(periodic_dims), list(rbf_dims), settings,
                              [[t[6] for t in ts] for ts in per_output], band,
                              _affine_kernel(x, periodic_dims, rbf_dims, settings))
    else:
        results = forked_map(_run_task, tasks, settings.workers, progress=settings.progress)
    fitted, losses = [], []
    for o in range(y_all.shape[1]):
        runs = [r for t, r in zip(tasks, results) if t[0] == o and r is not None]
        if not runs:
            raise PipelineError(f"GP fit of output {o} failed on every restart (non-finite marginal likelihood)")
        hyp, loss = min(runs, key=lambda r: r[1])  # the first of equal losses, as restarts run in order
        if "mean" in hyp:  # raw units: h = μ + σ (w̃ · φ + c̃), so weights × σ, bias μ + σ c̃
            m = hyp["mean"]
            hyp = {**hyp, "mean": {**{k: (y_std[o] * np.asarray(m[k])).tolist() for k in ("weight", "sin", "cos")},
                                   "bias": float(y_mean[o] + y_std[o] * m["bias"])}}
        fitted.append(hyp)
        losses.append(loss)
    stacked = {key: [h[key] for h in fitted] for key in fitted[0] if key != "mean"}
    if settings.mean == "affine":
        stacked["mean"] = {key: [h["mean"][key] for h in fitted] for key in ("weight", "sin", "cos", "bias")}
    hypers = KernelHypers.from_dict({"periodic_dims": list(periodic_dims), "rbf_dims": list(rbf_dims), **stacked})
    return hypers, y_mean, y_std, losses


def _fit_on_least_squares_residuals(inputs, targets, periodic_dims, rbf_dims, settings: FitSettings):
    """fit_gps with the least-squares mean (module docstring): the line h of
    :mod:`pipeline.gp.least_squares_mean`, the constant-mean fit on y − h(s), and h as the
    hypers' mean with the residuals' mean in its bias."""
    s, y = np.asarray(inputs, dtype=np.float64), np.asarray(targets, dtype=np.float64)
    line, at_inputs = fit_least_squares_mean(s, y, list(periodic_dims), settings.period, settings.affine_ridge)
    hypers, r_mean, r_std, losses = fit_gps(s, y - at_inputs, periodic_dims, rbf_dims, replace(settings, mean="constant"))
    return replace(hypers, mean=replace(line, bias=line.bias + torch.as_tensor(r_mean))), r_mean, r_std, losses
