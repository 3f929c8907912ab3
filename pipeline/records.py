"""Typed records: one class per artifact kind, read and written here and nowhere else.

Each record knows its schema (pipeline/artifacts.py) and turns itself into a Parquet table and
back; reading checks that the artifact has the layout of the system asking (its coordinate
names and array widths), so an artifact of another robot is an error naming the file.

- :class:`Transitions`: (x_t, u_t, x_{t+T}) rows (collect, ingest, cluster).
- :class:`GPModel`: the training set and hyperparameters of a fitted GP (fit); ``dynamics()``.
- :class:`Rollout`: one closed-loop run, step by step (evaluate, robustness; read by reports).
- :class:`PushSweep`: pushes survived per impulse and controller (robustness).
- :class:`PredictionErrors`: open-loop prediction errors per model, horizon and state (offline).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar, Iterable

import numpy as np
import polars as pl

from pipeline import artifacts
from pipeline.errors import ArtifactError
from pipeline.systems.base import Coordinates


def _check_names(art: artifacts.Artifact, coords: Coordinates | None, owner: str) -> None:
    """The artifact's recorded state and input names (if any) are ``coords``'."""
    if coords is None:
        return
    for key, names in (("state_names", coords.state_names), ("input_names", coords.input_names)):
        found = art.meta.get(key)
        if found is not None and list(found) != list(names):
            raise ArtifactError(f"{art.path}: {key} {list(found)} are not those of {owner} ({list(names)}): "
                                "an artifact of another system")


def _describe(coords: Coordinates, owner: str) -> str:
    return f"{owner} ({', '.join(coords.state_names)} | {', '.join(coords.input_names)})"


@dataclass
class Transitions:
    """Rows (x, u, x_next) of one hold period; ``source_row`` indexes the collected set."""

    x: np.ndarray  # (n, nx)
    u: np.ndarray  # (n, nu)
    x_next: np.ndarray  # (n, nx)
    source_row: np.ndarray  # (n,) int
    meta: dict[str, Any] = field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.x)

    def to_frame(self) -> pl.DataFrame:
        return artifacts.transitions_frame(self.x, self.u, self.x_next, self.source_row)

    def write(self, path: Path, *, config: Any, inputs: Iterable = ()) -> Path:
        return artifacts.write_artifact(path, self.to_frame(), artifacts.TRANSITIONS, config=config,
                                        inputs=inputs, meta=self.meta)

    @classmethod
    def read(cls, path: Path, coords: Coordinates | None = None, owner: str = "this system") -> "Transitions":
        """Read ``path``; with ``coords``, check the names and widths are that system's."""
        art = artifacts.read_artifact(path, artifacts.TRANSITIONS)
        if coords is not None:
            _check_names(art, coords, owner)
            artifacts.check_widths(art, {"x": coords.nx, "u": coords.nu, "x_next": coords.nx},
                                   _describe(coords, owner))
        x, u, x_next = (artifacts.to_numpy(art.frame, c) for c in ("x", "u", "x_next"))
        if len(x) == 0:
            raise ArtifactError(f"{path}: no transitions (an empty table)")
        for column, values in (("x", x), ("u", u), ("x_next", x_next)):
            bad = np.flatnonzero(~np.isfinite(values).all(axis=1))
            if bad.size:
                raise ArtifactError(f"{path}: {column} is not finite in {bad.size} row(s), the first row {bad[0]}")
        return cls(x, u, x_next, art.frame["source_row"].to_numpy(), dict(art.meta))


@dataclass
class _FittedModel:
    """A model fitted on a training set: inputs s (n, d), targets y (n, n_out) (Δx of the learned
    states) and the fit's meta (its parameters and layout: input_index, output_index,
    kinematics, state and input names, period). Subclasses name their SCHEMA and build dynamics."""

    s: np.ndarray
    y: np.ndarray
    meta: dict[str, Any]

    SCHEMA: ClassVar[artifacts.Schema]

    def write(self, path: Path, *, config: Any, inputs: Iterable = ()) -> Path:
        frame = pl.DataFrame({"s": artifacts.array_column(self.s), "y": artifacts.array_column(self.y)})
        return artifacts.write_artifact(path, frame, self.SCHEMA, config=config, inputs=inputs, meta=self.meta)

    @classmethod
    def read(cls, path: Path, coords: Coordinates | None = None, owner: str = "this system"):
        art = artifacts.read_artifact(path, cls.SCHEMA)
        _check_names(art, coords, owner)
        meta = art.meta
        artifacts.check_widths(art, {"s": len(meta["input_index"]), "y": len(meta["output_index"])},
                               "its own meta (input_index, output_index)")
        return cls(artifacts.to_numpy(art.frame, "s"), artifacts.to_numpy(art.frame, "y"), dict(meta))

    def layout(self) -> dict:
        """The dynamics' layout keywords from the meta."""
        m = self.meta
        return {"input_index": m["input_index"], "nx": len(m["state_names"]), "nu": len(m["input_names"]),
                "period": m["period"], "output_index": m.get("output_index"),
                "kinematics": tuple(m["kinematics"]) if m.get("kinematics") is not None else None}


@dataclass
class GPModel(_FittedModel):
    """A fitted GP: the training set and the fit's hyperparameters and target standardisation."""

    SCHEMA: ClassVar[artifacts.Schema] = artifacts.GP_MODEL

    def posterior(self):
        """The GP posterior of this training set and these hyperparameters: exact, or with meta
        ``inducing_index`` the sparse posterior on those rows of s (pipeline.gp.sparse)."""
        from pipeline.gp.kernel import KernelHypers
        from pipeline.gp.posterior import GPPosterior

        m = self.meta
        hypers, y_mean, y_std = KernelHypers.from_dict(m["hypers"]), np.array(m["y_mean"]), np.array(m["y_std"])
        if "inducing_index" in m:
            from pipeline.gp.sparse import SparseGPPosterior

            rows = np.asarray(m["inducing_index"], dtype=np.int64)
            if rows.size == 0 or rows.min() < 0 or rows.max() >= len(self.s):
                raise ArtifactError(f"sparse GP: inducing_index must name rows of its {len(self.s)} training points")
            return SparseGPPosterior(self.s, self.y, self.s[rows], hypers, y_mean, y_std, m["sparse"]["jitter"])
        return GPPosterior(self.s, self.y, hypers, y_mean, y_std)

    def dynamics(self):
        """x⁺ = x + h(x, u) with h the posterior mean (pipeline.dynamics.GPDynamics); for a fit of
        an analytic model's residual (meta ``residual_of``), x⁺ = F(x, u) + h (ResidualDynamics)."""
        from pipeline.dynamics import GPDynamics, ResidualDynamics

        layout = self.layout()
        if "residual_of" in self.meta:
            from pipeline.gp.training import nominal_dynamics

            nominal = nominal_dynamics(self.meta["residual_of"], layout["period"])
            names = list(nominal.system.state_names) + list(nominal.system.input_names)
            if names != self.meta["state_names"] + self.meta["input_names"]:
                raise ArtifactError(f"residual GP fitted on {self.meta['state_names']} / {self.meta['input_names']}, "
                                    f"its nominal model {self.meta['residual_of']['model']} has {names}")
            return ResidualDynamics(nominal, self.posterior(), layout["input_index"], layout["output_index"])
        return GPDynamics(self.posterior(), **layout)


@dataclass
class AffineModel(_FittedModel):
    """The least-squares baseline Δx ≈ W s + b on the GP's training set and layout
    (pipeline/linear_model.py); ``meta`` holds W, b (``fit``) and the ridge."""

    SCHEMA: ClassVar[artifacts.Schema] = artifacts.AFFINE_MODEL

    def dynamics(self):
        """x⁺ = x + W s + b for the learned states (pipeline.dynamics.AffineDynamics)."""
        from pipeline.dynamics import AffineDynamics
        from pipeline.linear_model import AffineFit

        return AffineDynamics(AffineFit.from_dict(self.meta["fit"]), **self.layout())


# Why a closed loop ended (Rollout.stop_reason).
RAN_FULL = "ran full duration"
FINISHED = "task finished"
FELL = "fell"
NONFINITE_STATE = "non-finite state"  # the plant returned a NaN or inf: nothing further is measured
NONFINITE_PREDICTION = "non-finite prediction"  # the MPC's model predicted a NaN or inf
STOP_REASONS = (RAN_FULL, FINISHED, FELL, NONFINITE_STATE, NONFINITE_PREDICTION)

_ROLLOUT_ARRAYS = ("x", "u", "x_next", "x_pred_next", "x_ref", "plan_x", "plan_u")


@dataclass
class Rollout:
    """Per-step records of a closed-loop run (n steps): one type from the loop to the figures.

    Wall-clock times (``linearize_s``, ``solve_s``, ``step_s``) live only in the run that measured
    them (a sidecar artifact keeps them apart); a rollout read back has them as None. ``meta``
    holds what the stage that ran it recorded (task outcome, model name, pushes, ...).
    """

    t: np.ndarray  # (n,) time of the measurement
    x: np.ndarray  # (n, nx) measured state
    u: np.ndarray  # (n, nu) applied input (with exploration noise, if any)
    x_next: np.ndarray  # (n, nx) state after the hold
    x_pred_next: np.ndarray  # (n, nx) the plan's first predicted state
    x_ref: np.ndarray  # (n, nx) the reference the MPC tracked
    goals_reached: np.ndarray  # (n,) goals reached before this step
    plan_x: np.ndarray  # (n, N+1, nx)
    plan_u: np.ndarray  # (n, N, nu)
    status: list[str]
    fell: bool
    goals_total_reached: int
    stop_reason: str = RAN_FULL  # one of STOP_REASONS
    period: float | None = None  # s, the hold period
    linearize_s: np.ndarray | None = None
    solve_s: np.ndarray | None = None
    step_s: np.ndarray | None = None
    meta: dict[str, Any] = field(default_factory=dict)
    tightening_std: np.ndarray | None = None  # (n, N+1, nx) σ_k an uncertainty-aware MPC tightened its bounds by

    @property
    def one_step_error(self) -> np.ndarray:
        """‖x_pred_next − x_next‖₂ per step."""
        return np.linalg.norm(self.x_pred_next - self.x_next, axis=1)

    @property
    def qp_not_solved(self) -> int:
        """Steps whose QP status was not ``solved``."""
        return int(sum(s != "solved" for s in self.status))

    def to_frame(self) -> pl.DataFrame:
        n = len(self.t)
        columns = {"step": pl.Series(np.arange(n), dtype=pl.Int64), "t": pl.Series(self.t, dtype=pl.Float64)}
        columns.update({c: artifacts.array_column(getattr(self, c)) for c in _ROLLOUT_ARRAYS[:5]})
        columns.update(goals_reached=pl.Series(self.goals_reached, dtype=pl.Int64),
                       one_step_error=pl.Series(self.one_step_error, dtype=pl.Float64),
                       plan_x=artifacts.array_column(self.plan_x), plan_u=artifacts.array_column(self.plan_u),
                       status=pl.Series(self.status, dtype=pl.String))
        if self.tightening_std is not None:
            columns["tightening_std"] = artifacts.array_column(self.tightening_std)
        return pl.DataFrame(columns)

    def write(self, path: Path, *, config: Any, inputs: Iterable = (), meta: dict | None = None) -> Path:
        """Write the per-step table; meta = the run's own outcome (fell, goals, stop reason, period)
        plus ``meta``."""
        own = {"fell": self.fell, "goals_total_reached": int(self.goals_total_reached),
               "stop_reason": self.stop_reason, "period": self.period}
        return artifacts.write_artifact(path, self.to_frame(), artifacts.CLOSED_LOOP, config=config,
                                        inputs=inputs, meta={**own, **(meta or {})})

    def timing_frame(self) -> pl.DataFrame:
        n = len(self.t)
        return pl.DataFrame({"step": pl.Series(np.arange(n), dtype=pl.Int64), "linearize_s": self.linearize_s,
                             "solve_s": self.solve_s, "step_s": self.step_s})

    @classmethod
    def read(cls, path: Path) -> "Rollout":
        art = artifacts.read_artifact(path, artifacts.CLOSED_LOOP)
        f, m = art.frame, dict(art.meta)
        arrays = {c: artifacts.to_numpy(f, c) for c in _ROLLOUT_ARRAYS}
        tightening_std = artifacts.to_numpy(f, "tightening_std") if "tightening_std" in f.columns else None
        return cls(t=f["t"].to_numpy(), goals_reached=f["goals_reached"].to_numpy(), status=f["status"].to_list(),
                   fell=bool(m.get("fell", False)), goals_total_reached=int(m.get("goals_total_reached", 0)),
                   stop_reason=m.get("stop_reason", RAN_FULL), period=m.get("period"), meta=m,
                   tightening_std=tightening_std, **arrays)


@dataclass
class PushSweep:
    """One row per (impulse, controller): pushes survived, a fall, why the run stopped."""

    rows: list[dict]
    meta: dict[str, Any] = field(default_factory=dict)

    SCHEMA = {"impulse": pl.Float64, "model": pl.String, "pushes": pl.Int64, "pushes_survived": pl.Int64,
              "fell": pl.Boolean, "stop_reason": pl.String}

    def write(self, path: Path, *, config: Any, inputs: Iterable = ()) -> Path:
        frame = pl.DataFrame(self.rows, schema=self.SCHEMA)
        return artifacts.write_artifact(path, frame, artifacts.PUSH_SWEEP, config=config, inputs=inputs,
                                        meta=self.meta)

    @classmethod
    def read(cls, path: Path) -> "PushSweep":
        art = artifacts.read_artifact(path, artifacts.PUSH_SWEEP)
        return cls(art.frame.to_dicts(), dict(art.meta))


@dataclass
class PredictionErrors:
    """One row per (dataset, model, horizon H, state): the H-step open-loop RMS error on held-out
    logs, that RMS over the std of the state's H-step change there, and the windows ``n`` it is
    taken over (definitions: pipeline/prediction.py). ``meta`` holds the state names, the logs."""

    rows: list[dict]
    meta: dict[str, Any] = field(default_factory=dict)

    SCHEMA = {"dataset": pl.String, "model": pl.String, "horizon": pl.Int64, "state": pl.String,
              "rmse": pl.Float64, "normalised_rmse": pl.Float64, "n": pl.Int64}

    def write(self, path: Path, *, config: Any, inputs: Iterable = ()) -> Path:
        frame = pl.DataFrame(self.rows, schema=self.SCHEMA)
        return artifacts.write_artifact(path, frame, artifacts.PREDICTION_ERRORS, config=config, inputs=inputs,
                                        meta=self.meta)

    @classmethod
    def read(cls, path: Path, coords: Coordinates | None = None, owner: str = "this system") -> "PredictionErrors":
        """Read ``path``; with ``coords``, check the recorded state and input names are that system's."""
        art = artifacts.read_artifact(path, artifacts.PREDICTION_ERRORS)
        _check_names(art, coords, owner)
        return cls(art.frame.to_dicts(), dict(art.meta))
