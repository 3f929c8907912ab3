"""The Python API: fit, predict, linearise and control from numpy arrays, for notebooks and robot
loops. No Hydra, no artifacts folder; the same code as the stages.

.. code-block:: python

    from pipeline import api
    model = api.fit(x, u, x_next, period=0.05, state_names=["theta", "theta_dot"],
                    input_names=["u"], angle_states=["theta"])
    x1 = model.predict(x0, u0)              # x⁺ = x + m(x, u), the GP posterior mean
    A, B, C = model.affine(x0, u0)          # x⁺ ≈ A x + B u + C near (x0, u0)
    model.save("gp.parquet")                # the fit stage's GPModel record
    ctrl = api.Controller(model, "pendulum", target=[0.0, 0.0])   # conf/mpc/pendulum.yaml
    u = ctrl.step(x_measured)               # one LTV-MPC step (Algorithm 1)

- :func:`fit` is the fit stage's computation (``stages/fit.py``) on arrays: targets
  Δx = x_next − x for the states ``gp_outputs``, inputs s = [x; u][gp_inputs] laid out by
  :mod:`pipeline.gp.layout`, :func:`pipeline.gp.fit.fit_gps` with a periodic kernel on the angle
  states; it returns the same :class:`pipeline.records.GPModel` record the stage writes.
- :class:`LearnedModel` wraps a record: :class:`pipeline.dynamics.GPDynamics` (predict, affine),
  :class:`pipeline.gp.posterior.GPPosterior` (variance), :func:`pipeline.affine.continuous_from_discrete`.
  :func:`load_model` reads a record written by :meth:`LearnedModel.save` or by the fit stage.
- :class:`Controller` is :class:`pipeline.mpc.controller.LTVMPC` built as the evaluate stage
  builds it (``stages/factories.make_controller``), from MPC settings in the format of
  ``conf/mpc/*.yaml`` checked against the same schema (an unknown key is an error).

Points: ``x`` (nx,) and ``u`` (nu,) for one point, or (n, nx) and (n, nu) for a batch; every
method returns the matching shape (the batch axis dropped for one point).
"""

from __future__ import annotations

import dataclasses
import os
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
import yaml
from omegaconf import OmegaConf

from pipeline import config as schema
from pipeline.affine import continuous_from_discrete
from pipeline.clustering import MAX_LINKAGE_ROWS, reduce_transitions
from pipeline.gp.fit import FitSettings
from pipeline.gp.sparse import SparseSettings
from pipeline.gp.training import fit_record, sparse_record
from pipeline.mpc.controller import LTVMPC, MPCSettings, StepResult, settings_from_config
from pipeline.records import GPModel
from pipeline.resources import conf_dir
from pipeline.systems.base import Coordinates, NamedCoordinates
from pipeline.uncertainty import increment_variance

__all__ = ["fit", "fit_record", "LearnedModel", "load_model", "Controller", "mpc_settings", "read_mpc_yaml"]

_M = schema.ModelConfig  # the fit stage's defaults (conf/model/gp.yaml repeats them)


# --- fit ---------------------------------------------------------------------------------------
def fit(x, u, x_next, period: float, *, state_names: Sequence[str] | None = None,
        input_names: Sequence[str] | None = None, angle_states: Sequence[str] = (),
        gp_inputs: Sequence[str] | None = None, gp_outputs: Sequence[str] | None = None,
        restarts: int = _M.restarts, max_iter: int = _M.max_iter, noise_floor: float = _M.noise_floor,
        noise_init: float = _M.noise_init, periodic_period: float = _M.periodic_period,
        mean: str = "constant", lengthscale_bounds: tuple[float, float] | None = None, seed: int = 0,
        workers: int = 1, dataset: str = "api", engine: str = _M.engine.value, inducing: int | None = None,
        sparse_hypers: str = _M.sparse_hypers.value, sparse_max_iter: int = _M.sparse_max_iter) -> "LearnedModel":
    """One GP per learned state on transitions (x_t, u_t, x_{t+T}), as ``stage=fit`` does: exact,
    or sparse with ``inducing``.

    x, x_next (n, nx) and u (n, nu) (or (n,) for one input) are float arrays of transitions whose
    input was held for ``period`` seconds. Names default to ``x0, x1, …`` and ``u0, …``;
    ``angle_states`` (state names) get the periodic kernel (period ``periodic_period``, 2π on
    radians) where they are GP inputs; ``gp_inputs`` (names among states and inputs; default all)
    are the GP's inputs s; ``gp_outputs`` (state names; default all) the states whose increment is
    learned (only X, Y may be left out, propagated kinematically: pipeline/gp/layout.py).
    The fit settings are :class:`pipeline.gp.fit.FitSettings`' (defaults: conf/model/gp.yaml,
    except ``workers``); the result does not depend on ``workers``. ``engine`` (closed_form |
    gpytorch | batched) is how each (output, restart) fit runs (pipeline/gp/fit.py). Torch's thread
    count is left as it is (the stages pin it to ``model.threads``).

    ``inducing`` = m: a sparse GP on all n transitions (pipeline/gp/sparse.py), as ``stage=fit``
    writes for a dataset with ``sparse_gp``: the exact GP is fitted on the m rows that Ward
    clustering keeps (pipeline/clustering.py), which are then the inducing points, and its
    hyperparameters are the start of ``sparse_hypers`` (subset | bound; ``sparse_max_iter``
    L-BFGS iterations on the bound). Needs ``mean="constant"``.

    Raises ValueError for arrays or names that do not fit together, pipeline.errors.ConfigError
    for ``gp_inputs`` / ``gp_outputs`` outside the coordinates.
    """
    x, u, x_next = _transitions(x, u, x_next)
    coords = _coordinates(state_names, input_names, angle_states, x.shape[1], u.shape[1])
    if not period > 0:
        raise ValueError(f"period: must be > 0 s, got {period}")
    gp_inputs = list(coords.state_names + coords.input_names) if gp_inputs is None else list(gp_inputs)
    gp_outputs = None if gp_outputs is None else list(gp_outputs)
    settings = FitSettings(restarts=restarts, max_iter=max_iter, noise_floor=noise_floor, noise_init=noise_init,
                           period=periodic_period, seed=seed, workers=workers, mean=mean,
                           lengthscale_bounds=lengthscale_bounds, engine=engine)
    provenance = {"model": dataclasses.asdict(settings), "seed": seed, "gp_inputs": gp_inputs,
                  "gp_outputs": gp_outputs}
    if inducing is None:
        return LearnedModel(fit_record(x, u, x_next, coords, gp_inputs, gp_outputs, float(period), settings, dataset),
                            provenance)
    if mean != "constant":
        raise ValueError(f"inducing: a sparse GP needs mean='constant', got {mean!r}")
    sparse = SparseSettings(hypers=sparse_hypers, max_iter=sparse_max_iter, noise_floor=noise_floor, workers=workers,
                            lengthscale_bounds=lengthscale_bounds)
    if not 1 <= inducing <= min(len(x), MAX_LINKAGE_ROWS):
        raise ValueError(f"inducing: need 1 <= m <= {min(len(x), MAX_LINKAGE_ROWS)} (the transitions, the "
                         f"clustering's row limit), got {inducing}")
    rows = reduce_transitions(x, u, x_next, "agglomerative", inducing)
    exact = fit_record(x[rows], u[rows], x_next[rows], coords, gp_inputs, gp_outputs, float(period), settings, dataset)
    provenance["sparse"] = dataclasses.asdict(sparse)
    return LearnedModel(sparse_record(x, u, x_next, rows, exact, sparse), provenance)


def _transitions(x, u, x_next) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    x, u, x_next = (np.asarray(a, dtype=np.float64) for a in (x, u, x_next))
    if u.ndim == 1:
        u = u[:, None]
    for name, a in (("x", x), ("u", u), ("x_next", x_next)):
        if a.ndim != 2 or len(a) == 0:
            raise ValueError(f"{name}: need a 2-D array (n, width) of n ≥ 1 transitions, got shape {a.shape}")
        bad = np.flatnonzero(~np.isfinite(a).all(axis=1))
        if bad.size:
            raise ValueError(f"{name}: row {bad[0]} holds a NaN or inf ({bad.size} such rows)")
    if not len(x) == len(u) == len(x_next):
        raise ValueError(f"x, u, x_next: need one row per transition, got {len(x)}, {len(u)}, {len(x_next)} rows")
    if x_next.shape[1] != x.shape[1]:
        raise ValueError(f"x_next: has {x_next.shape[1]} columns, x has {x.shape[1]}")
    return x, u, x_next


def _coordinates(state_names, input_names, angle_states, nx: int, nu: int) -> Coordinates:
    states = tuple(f"x{i}" for i in range(nx)) if state_names is None else tuple(state_names)
    inputs = tuple(f"u{j}" for j in range(nu)) if input_names is None else tuple(input_names)
    for key, names, width in (("state_names", states, nx), ("input_names", inputs, nu)):
        if len(names) != width:
            raise ValueError(f"{key}: {len(names)} names for {width} columns")
        if len(set(names)) != len(names):
            raise ValueError(f"{key}: repeats a name: {list(names)}")
    if set(states) & set(inputs):
        raise ValueError(f"input_names: share names with state_names: {sorted(set(states) & set(inputs))}")
    unknown = [a for a in angle_states if a not in states]
    if unknown:
        raise ValueError(f"angle_states: {unknown} are not among state_names {list(states)}")
    return Coordinates(states, inputs, tuple(angle_states))


# --- the learned model -------------------------------------------------------------------------
class LearnedModel(NamedCoordinates):
    """x⁺ = x + m(x, u): the GP posterior mean of the increment, over one hold period (for a
    record of an analytic model's residual, ``gp_residual``: x⁺ = F(x, u) + m(x, u), and
    :meth:`variance` is the residual GP's).

    Attributes: ``record`` (:class:`pipeline.records.GPModel`), ``dynamics``
    (:class:`pipeline.dynamics.GPDynamics` or :class:`pipeline.dynamics.ResidualDynamics`: what
    the MPC linearises), ``posterior``
    (:class:`pipeline.gp.posterior.GPPosterior`), ``state_names``, ``input_names``,
    ``angle_states``, ``learned_states`` (the states the GP predicts, in :meth:`variance`'s column
    order), ``period`` [s].
    """

    def __init__(self, record: GPModel, provenance: Mapping | None = None):
        m = record.meta
        self.record = record
        self.provenance = dict(provenance or {})  # the settings a save records (config hash)
        self.state_names, self.input_names = tuple(m["state_names"]), tuple(m["input_names"])
        self.period = float(m["period"])
        self.dynamics = record.dynamics()
        self.posterior = self.dynamics.posterior
        if m.get("angle_states") is not None:
            self.angle_states = tuple(m["angle_states"])
        else:  # a fit stage record: the angle states are the periodic GP inputs
            periodic = {m["gp_inputs"][i] for i in m["hypers"]["periodic_dims"]}
            self.angle_states = tuple(n for n in self.state_names if n in periodic)
        self.learned_states = tuple(self.state_names[i] for i in self.dynamics.output_index)

    def _points(self, x, u) -> tuple[np.ndarray, np.ndarray, bool]:
        x, u = np.asarray(x, dtype=np.float64), np.asarray(u, dtype=np.float64)
        one = x.ndim == 1
        x2 = x.reshape(1, -1) if one else x
        u2 = u.reshape(len(x2), -1) if u.ndim <= 1 and u.size == len(x2) * self.nu else u  # scalar, (n,) for nu = 1
        if x2.ndim != 2 or x2.shape[1] != self.nx or u2.ndim != 2 or u2.shape != (len(x2), self.nu):
            raise ValueError(f"x {x.shape}, u {u.shape}: need x (nx,) and u (nu,), or x (n, nx) and u (n, nu), "
                             f"with nx = {self.nx}, nu = {self.nu}")
        return x2, u2, one

    def predict(self, x, u) -> np.ndarray:
        """x⁺ = x + m(x, u) (planar kinematics for X, Y where they are not learned): like x."""
        x2, u2, one = self._points(x, u)
        out = self.dynamics.predict(x2, u2)
        return out[0] if one else out

    def variance(self, x, u, *, noise: bool = False) -> np.ndarray:
        """Var[x⁺_i | x, u] for each learned state i (columns: ``learned_states``), raw units².

        With x taken as exact, Var x⁺_i = Var m_i(s): the GP's posterior variance of the latent
        increment at s = [x; u][gp_inputs],
        σ_i² (k_i(s, s) − k_i(s, S)(K_i + σ_{n,i}² I)⁻¹ k_i(S, s)) with σ_i the target scale (for a
        sparse model, its collapsed posterior's: :class:`pipeline.gp.sparse.SparseGPPosterior`).
        Included with ``noise=True``: the observation noise σ_i² σ_{n,i}² (the variance of a new
        measurement of x⁺ rather than of its mean). Never included: the uncertainty of x or u
        themselves, of the hyperparameters or of the fitted prior mean (point estimates), the
        covariance between states (one independent GP each), and the kinematic states X, Y
        where they are not learned. (n, n_learned), or (n_learned,) for one point.
        """
        x2, u2, one = self._points(x, u)
        s = np.concatenate([x2, u2], axis=1)[:, self.dynamics.input_index]
        var = self.posterior.variance(s)
        if noise:
            var = var + (self.posterior.hypers.noise * self.posterior.y_std**2).numpy()
        return var[0] if one else var

    def affine(self, x, u) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """x⁺ ≈ A x + B u + C near (x̄, ū): A = I + ∂h/∂x, B = ∂h/∂u, C = x̄ + h − A x̄ − B ū
        (the closed-form GP Jacobian, :func:`pipeline.affine.discrete_affine`).
        A (n, nx, nx), B (n, nx, nu), C (n, nx); the batch axis dropped for one point."""
        x2, u2, one = self._points(x, u)
        A, B, C = self.dynamics.affine(x2, u2)
        return (A[0], B[0], C[0]) if one else (A, B, C)

    def continuous(self, x, u) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """ẋ ≈ A_c x + B_c u + C_c, the affine ODE whose exact sample-and-hold flow over ``period``
        is :meth:`affine`'s model: A_c = log(A)/T, B_c = Φ⁻¹B, C_c = Φ⁻¹C, Φ = ∫₀ᵀ e^{A_c τ} dτ
        (:func:`pipeline.affine.continuous_from_discrete`; ValueError where log A is not real)."""
        x2, u2, one = self._points(x, u)
        A_c, B_c, C_c = continuous_from_discrete(*self.dynamics.affine(x2, u2), self.period)
        return (A_c[0], B_c[0], C_c[0]) if one else (A_c, B_c, C_c)

    def save(self, path: str | os.PathLike) -> Path:
        """Write the GPModel record (the fit stage's Parquet artifact, atomically); returns the path."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        return self.record.write(path, config=self.provenance or {"meta": self.record.meta})


def load_model(path: str | os.PathLike) -> LearnedModel:
    """A GPModel record, written by :meth:`LearnedModel.save` or by ``stage=fit``
    (``<paths.data>/<system>/fit/<dataset>.parquet``). pipeline.errors.ArtifactError if it is not one."""
    return LearnedModel(GPModel.read(Path(path)))


# --- the controller ----------------------------------------------------------------------------
def read_mpc_yaml(path: str | os.PathLike) -> dict:
    """An MPC settings file in the format of conf/mpc/*.yaml, its ``defaults`` list merged as Hydra
    merges it (sibling file names and ``_self_``, which goes last when not listed)."""
    return _read_mpc_yaml(Path(path), ())


def _read_mpc_yaml(path: Path, chain: tuple[Path, ...]) -> dict:
    path = path.resolve()
    if path in chain:
        raise ValueError(f"{path}: its defaults list includes itself (via {' -> '.join(p.name for p in chain)})")
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such MPC settings file")
    data = yaml.safe_load(path.read_text()) or {}
    if not isinstance(data, dict):
        raise ValueError(f"{path}: not a mapping of MPC settings")
    defaults = data.pop("defaults", None) or []
    if "_self_" not in defaults:
        defaults = [*defaults, "_self_"]
    merged = OmegaConf.create()
    for entry in defaults:
        if entry == "_self_":
            merged = OmegaConf.merge(merged, data)
        elif isinstance(entry, str) and "/" not in entry and "@" not in entry:
            merged = OmegaConf.merge(merged, _read_mpc_yaml(path.parent / f"{entry}.yaml", (*chain, path)))
        else:
            raise ValueError(f"{path}: defaults entry {entry!r}: only sibling file names and _self_ are understood")
    return OmegaConf.to_container(merged)


def _mpc_mapping(mpc: Mapping | str | os.PathLike) -> dict:
    """A dict, a path to a YAML file, or the name of a shipped tuning (conf/mpc/<name>.yaml)."""
    if isinstance(mpc, Mapping):
        return dict(mpc)
    path = Path(mpc)
    if path.suffix in (".yaml", ".yml") or path.exists():
        return read_mpc_yaml(path)
    shipped = conf_dir() / "mpc"
    if not (shipped / f"{mpc}.yaml").is_file():
        names = sorted(p.stem for p in shipped.glob("*.yaml"))
        raise ValueError(f"mpc: '{mpc}' is neither a file nor a shipped tuning ({', '.join(names)})")
    return read_mpc_yaml(shipped / f"{mpc}.yaml")


def mpc_settings(mpc: Mapping | str | os.PathLike, target, coords: Coordinates, tightened: bool = False) -> MPCSettings:
    """MPCSettings from conf/mpc/*.yaml-style settings, checked as ``python -m pipeline`` checks them:
    the schema (:class:`pipeline.config.MPCConfig`: unknown keys, types, choices, missing values)
    and the ranges and lengths against ``coords`` (:func:`pipeline.config.check`'s MPC part).
    ``target`` (nx,) is the reference x_ref; ``tightened``: the uncertainty-aware variant's
    settings (``mpc.tightened``)."""
    node = OmegaConf.merge(OmegaConf.structured(schema.MPCConfig), _mpc_mapping(mpc))
    m = OmegaConf.to_container(node, resolve=True, throw_on_missing=True)
    schema._mpc(m, schema._Shape(coords))
    return settings_from_config(m, _target(target, coords.nx).tolist(), tightened)


def _target(x_ref, nx: int) -> np.ndarray:
    x_ref = np.asarray(x_ref, dtype=np.float64)
    if x_ref.shape != (nx,) or not np.isfinite(x_ref).all():
        raise ValueError(f"target: need {nx} finite values, got {x_ref.tolist()}")
    return x_ref


class Controller:
    """LTV-MPC by Algorithm 1 (:class:`pipeline.mpc.controller.LTVMPC`) on a dynamics model.

    ``model``: a :class:`LearnedModel` (its angle states are wrapped) or any
    :class:`pipeline.dynamics.DynamicsModel` (``angle_indices`` then says which states are
    angles). ``mpc``: a dict in the format of conf/mpc/*.yaml, the path of such a file, or the
    name of a shipped one (``"pendulum"``); the QP form is the settings' ``qp_form``
    (conf/mpc/*.yaml: condensed, the fast path). Each :meth:`step` minimises, from the measured
    state, Σ_k (x_k − r)ᵀQ(x_k − r) + u_kᵀRu_k + (x_N − r)ᵀQ_f(x_N − r) over the model
    linearised along the shifted previous plan, and returns u*_0. ``last`` holds the last step's
    :class:`pipeline.mpc.controller.StepResult` (plan, QP status, times): a status other than
    ``solved`` means the input came from the shifted previous plan.
    """

    def __init__(self, model, mpc: Mapping | str | os.PathLike, target, *,
                 angle_indices: Sequence[int] | None = None, tightened: bool = False):
        if isinstance(model, LearnedModel):
            coords = Coordinates(model.state_names, model.input_names, model.angle_states)
            dynamics = model.dynamics
            angles = model.angle_indices if angle_indices is None else list(angle_indices)
        else:
            coords = Coordinates(tuple(f"x{i}" for i in range(model.nx)), tuple(f"u{j}" for j in range(model.nu)))
            dynamics, angles = model, list(angle_indices or ())
        self.model, self.nx, self.nu = model, coords.nx, coords.nu
        self.settings = mpc_settings(mpc, target, coords, tightened)
        variance = None
        if tightened:
            if not isinstance(model, LearnedModel):
                raise ValueError("tightened=True needs a LearnedModel (its GP's variance tightens the bounds)")
            if self.settings.x_lo is None and self.settings.x_hi is None:
                raise ValueError("tightened=True needs mpc.tightened.x_lo or x_hi (the state bounds it tightens)")
            variance = increment_variance(model.record)
        self.mpc = LTVMPC(dynamics, self.settings, angles, variance=variance)
        self.last: StepResult | None = None

    @classmethod
    def from_artifacts(cls, model_path: str | os.PathLike, mpc: Mapping | str | os.PathLike, target,
                       **kwargs) -> "Controller":
        """The controller on the GPModel record at ``model_path`` (:func:`load_model`)."""
        return cls(load_model(model_path), mpc, target, **kwargs)

    @property
    def target(self) -> np.ndarray:
        return self.mpc.x_ref.copy()

    def set_target(self, x_ref) -> None:
        """Track ``x_ref`` (nx,) from the next step on (the plan is kept)."""
        self.mpc.set_reference(_target(x_ref, self.nx))

    def reset(self) -> None:
        """Forget the plan: the next step starts from a zero-input guess with the settings'
        ``first_step_iterations`` SQP iterations, as at t = 0."""
        self.mpc.reset()
        self.last = None

    def step(self, x) -> np.ndarray:
        """u (nu,) to hold for the model's period from the measured state ``x`` (nx,)."""
        x = np.asarray(x, dtype=np.float64)
        if x.shape != (self.nx,) or not np.isfinite(x).all():
            raise ValueError(f"x: need {self.nx} finite values, got {x.tolist()}")
        self.last = self.mpc.step(x)
        return self.last.u.copy()
