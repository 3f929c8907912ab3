"""Structured config schema: Hydra validates every YAML file and override against it.

An unknown or misspelled key anywhere (file or command line) is a composition error; so is a
value outside its choices, since every choice-valued key is an :class:`enum.StrEnum` (members
compare equal to their strings, so ``settings.candidate == "rollout"`` holds). What types cannot
say (ranges, lengths against the system's nx and nu, periods on the physics grid, names that
become file names) :func:`check` checks once the config is composed.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from enum import StrEnum
from pathlib import PurePosixPath
from typing import Any, Optional

from hydra.core.config_store import ConfigStore
from omegaconf import MISSING, DictConfig, OmegaConf

from pipeline.errors import ConfigError


class StageName(StrEnum):
    collect = "collect"
    twin_logs = "twin_logs"
    ingest = "ingest"
    cluster = "cluster"
    fit = "fit"
    derive = "derive"
    evaluate = "evaluate"
    robustness = "robustness"
    offline = "offline"
    report = "report"
    ablations = "ablations"
    site = "site"
    bench = "bench"
    all = "all"  # the stages of stage.chain, in one process


ANALYTIC_PLANT = "analytic"  # system.plant: RK4 of the analytic model at physics_dt


class DatasetMethod(StrEnum):
    uniform = "uniform"
    mpc_task = "mpc_task"
    logs = "logs"


class SampleDesign(StrEnum):  # pipeline.sampling.sample_box
    uniform = "uniform"  # independent uniform draws (the paper's)
    sobol = "sobol"  # a scrambled Sobol' sequence over the state-input box (space-filling)
    lhs = "lhs"  # a Latin hypercube over the state-input box (one point per stratum of each coordinate)
    variance = "variance"  # sequential: each next sample where the GP's variance along its MPC's plans is largest


class ClusterMethod(StrEnum):
    passthrough = "passthrough"
    agglomerative = "agglomerative"
    variance = "variance"  # greedy posterior variance of a pilot GP (pipeline/variance_selection.py)


class TaskKind(StrEnum):
    hold = "hold"
    goals = "goals"


class Candidate(StrEnum):
    rollout = "rollout"
    shifted = "shifted"


class QPForm(StrEnum):  # pipeline.mpc.controller.QP_FORMS (tests/test_config.py ties them)
    sparse = "sparse"
    condensed = "condensed"


class GPMean(StrEnum):  # pipeline.gp.fit.MEANS (tests/test_gp_mean.py ties them)
    constant = "constant"  # the targets' mean: the fit before the affine mean, bit for bit
    affine = "affine"  # affine in the non-angle inputs, first harmonic in the angles; weights integrated out
    least_squares = "least_squares"  # the least-squares line (wrapped angles by sin, cos), fixed; the kernel fitted on its residuals


class SelectFallback(StrEnum):  # SELECT_CANDIDATES (tests/test_model_selection.py ties them)
    gp = "gp"
    gp_affine = "gp_affine"


class SparseHypers(StrEnum):  # pipeline.gp.sparse.HYPERS (tests/test_sparse_pipeline.py ties them)
    subset = "subset"  # the exact GP's fit on the inducing points, restandardised
    bound = "bound"  # L-BFGS on the collapsed (Titsias) bound from there, inducing points fixed


class FitEngine(StrEnum):  # pipeline.gp.fit.ENGINES (tests/test_gp_closed_form.py ties them)
    closed_form = "closed_form"  # torch's L-BFGS on the closed-form marginal likelihood, per (output, restart)
    gpytorch = "gpytorch"  # the same L-BFGS on GPyTorch's model: the reference
    batched = "batched"  # every (output, restart) as one vectorised BFGS in one process


class CommandMode(StrEnum):  # pipeline.logs.resample.COMMAND_MODES
    average = "average"  # u_k: the time-weighted mean of the commands over the interval
    hold = "hold"  # u_k: the last command logged at or before t_k + latency


# closed_loop.models / robustness.models stay lists of strings: an unquoted `true` reaches them
# as a bool, which an Enum field refuses; check() validates them against these names.
# gp: the GP with prior mean model.mean (the paper's: constant); gp_affine: the GP with the affine
# prior mean and bounded lengthscales (model.affine_mean_gp); affine: the least-squares baseline
# on the GP's points; gp_residual: the analytic model plus a GP of its residual
# (system.residual_gp); gp_sparse: a sparse GP on every transition with the clustered rows as
# inducing points (the dataset's sparse_gp); gp_select: gp or gp_affine, whichever has the lower
# one-step error on the collected transitions the clustering left out (model.gp_select,
# pipeline/model_selection.py); true / nominal: the analytic model.
# <gp model>_tight: that GP's uncertainty-aware MPC (mpc.tightened: state bounds tightened by the
# GP's propagated σ along each plan); it reads the GP's own record.
GP_MODEL_NAMES = ("gp", "gp_affine", "gp_select", "gp_sparse", "gp_residual")  # the models that are a GP record
TIGHT_SUFFIX = "_tight"
MODEL_NAMES = ("gp", "gp_affine", "gp_select", "affine", "gp_sparse", "gp_residual", "true", "nominal",
               *(f"{m}{TIGHT_SUFFIX}" for m in GP_MODEL_NAMES))


def tightened_base(name: str) -> str | None:
    """The GP model an uncertainty-aware controller ``<gp model>_tight`` runs on; None for any other name."""
    base = name.removesuffix(TIGHT_SUFFIX)
    return base if base != name and base in GP_MODEL_NAMES else None
# learned from the same training points alone: what a verdict compares (gp_sparse has seen more
# rows, gp_residual rests on the analytic model too: both are shown, never in a verdict;
# gp_select is fitted on the training points and chosen on the collected rows left out of them)
DATA_ONLY_MODELS = ("gp", "gp_affine", "gp_select", "affine")
LEARNED_MODELS = ("gp", "gp_affine", "gp_select", "affine", "gp_sparse", "gp_residual")  # the models stage=fit writes
SELECT_CANDIDATES = ("gp", "gp_affine")  # gp_select chooses between these fitted records


@dataclass
class StageConfig:
    name: StageName = MISSING
    description: str = ""
    # Stages the in-process chain runs (stage=all), in order.
    chain: list[StageName] = field(default_factory=list)


@dataclass
class LogSignalConfig:
    """Where one state or input lives in a log (see pipeline/logs/readers.py)."""

    column: Optional[str] = None  # CSV / Parquet column
    topic: Optional[str] = None  # MCAP / ROS 2 bag topic
    field: str = "data"  # dotted field path in the message
    index: Optional[int] = None  # element of an array field
    scale: float = 1.0  # multiply to SI units


@dataclass
class LogsConfig:
    """Robot logs for ``stage=ingest``: files, the signal mapping, resampling and sanity limits."""

    files: list[str] = field(default_factory=list)  # CSV, Parquet, MCAP files or ROS 2 bag directories
    time_column: str = "t"  # tables only; messages use their log time
    time_scale: float = 1.0  # multiply to seconds
    signals: dict[str, LogSignalConfig] = field(default_factory=dict)  # every state and input name
    command_latency_s: float = 0.0  # a command stamped up to this long after t_k is the one held from t_k
    # Inputs from the commands (each holds until the next): their mean over [t_k + latency, t_{k+1} + latency),
    # or the one held at t_k + latency. Commands at the control rate or slower are held either way.
    commands: CommandMode = CommandMode.average
    split_gap_s: float = 0.2  # a longer gap between samples splits the log into segments
    max_gap_s: float = 2.0  # a longer gap is an error
    plausible: dict[str, list[float]] = field(default_factory=dict)  # signal -> [lo, hi]


@dataclass
class DatasetConfig:
    """One training set of ``n`` transitions of one hold ``period``.

    ``method: uniform`` draws (x, u) from the boxes, by ``design`` (independent uniform draws, a
    space-filling Sobol' or Latin-hypercube design over the joint box, or ``variance``: from
    ``variance_initial`` uniform draws, each next sample where the GP is least sure along the plans
    of its MPC doing the closed-loop task in the GP's own model for ``variance_rollout_s``
    (default: the task's duration; pipeline/variance_design.py)); ``method: mpc_task`` records the
    nominal-model MPC doing the system's closed-loop task, with Gaussian input noise of
    ``exploration_std`` (clipped to the MPC's input bounds); ``method: logs`` is filled by
    ``stage=ingest`` from ``system.logs`` (then ``n`` is the most transitions kept).
    """

    n: int = MISSING
    period: float = MISSING
    method: DatasetMethod = DatasetMethod.uniform
    design: SampleDesign = SampleDesign.uniform  # method uniform: how (x, u) fill the box
    variance_initial: int = 4  # design variance: the uniform draws it starts from
    variance_rollout_s: Optional[float] = None  # design variance: s of imagined closed loop per sample
    state_low: Optional[list[float]] = None
    state_high: Optional[list[float]] = None
    input_low: Optional[list[float]] = None
    input_high: Optional[list[float]] = None
    exploration_std: Optional[list[float]] = None
    # method mpc_task: the exploration noise's correlation time [s] (a stationary AR(1) of std
    # exploration_std: a designed excitation with its power at low frequency); null: white
    exploration_correlation_s: Optional[float] = None
    gp_inputs: list[str] = MISSING  # names of the [x; u] coordinates the GP sees
    # States the GP learns (default: all). The others must be planar kinematics (X, Y).
    gp_outputs: Optional[list[str]] = None
    cluster: ClusterMethod = ClusterMethod.passthrough
    n_clusters: Optional[int] = None  # K: the rows agglomerative or variance keeps
    # cluster: variance: the rows of the pilot GP whose kernel scores the variance (the rows the
    # agglomerative clustering keeps at this count; pipeline/variance_selection.py)
    variance_pilot: int = 40
    # Also fit a sparse GP (closed-loop model gp_sparse) on all n transitions, with the rows the
    # clustering kept as its inducing points and the GP's hyperparameters as its start
    # (pipeline/gp/sparse.py; model.sparse_hypers).
    sparse_gp: bool = False


@dataclass
class PhaseConfig:
    """Phase-plot accuracy (paper Fig. 2): true ẋ against A_c x + B_c u + C_c on a grid."""

    dataset: str = MISSING
    grid: int = 100
    low: list[float] = MISSING
    high: list[float] = MISSING
    input: list[float] = MISSING


@dataclass
class ClosedLoopConfig:
    """A closed-loop run from ``x0`` for at most ``duration_s``.

    ``kind: hold``: success when |x − target| < tolerance holds to the end of the run.
    ``kind: goals``: the reference is ``target`` with the ``position`` states replaced by the
    current goal; the next goal once within ``goal_radius`` of it; a fall (|x_pitch − target_pitch|
    > ``fall_pitch_limit`` for the ``pitch`` state, or the plant's body touching the ground) ends the run.
    ``kind: package.module.Class``: a :class:`pipeline.tasks.Task` of one's own, built with
    ``target`` and ``task_args``; it decides references, falls and success (``stop_at_last_goal``:
    the run stops once it is ``finished``).
    """

    dataset: str = MISSING
    x0: list[float] = MISSING
    duration_s: float = MISSING
    target: list[float] = MISSING
    kind: str = TaskKind.hold.value  # hold | goals | the import path of a pipeline.tasks.Task subclass
    task_args: dict[str, Any] = field(default_factory=dict)  # a plug-in task's keyword arguments (besides target)
    tolerance: Optional[list[float]] = None
    goals: Optional[list[list[float]]] = None
    goal_radius: float = 1.0
    goal_lookahead: Optional[float] = None  # m: track a carrot at most this far toward the goal
    position: list[str] = field(default_factory=lambda: ["X", "Y"])  # the planar position states goals are in
    pitch: Optional[str] = None  # the state whose deviation beyond fall_pitch_limit is a fall
    fall_pitch_limit: Optional[float] = None
    stop_at_last_goal: bool = True  # False: keep holding the last goal until duration_s
    final_radius: Optional[float] = None  # success also needs the end within this of the last goal
    models: list[str] = field(default_factory=lambda: ["gp", "true"])
    true_model_substeps: int = 5


@dataclass
class TwinConfig:
    """A logger on the system's simulator: ``stage=twin_logs`` records the nominal MPC driving
    ``log_goals`` (cycled) on ``system.plant`` (with its ``plant_args`` and sensor noise) and writes
    robot-style logs, for a project without a real robot's logs.
    """

    log_duration_s: float = 60.0
    log_goals: list[list[float]] = field(default_factory=list)  # goals driven (cycled) while logging
    exploration_std: list[float] = field(default_factory=list)
    command_latency_s: float = 0.002  # commands are stamped this long after the state they answer
    # Logs to write (.csv, .mcap, else a ROS 2 bag directory): relative paths under <paths.data>/<system>/logs/.
    outputs: list[str] = field(default_factory=list)


@dataclass
class RobustnessConfig:
    """Pushes under an unmodelled disturbance (paper Figs. 6-7), for ``stage=robustness``.

    The GP of ``dataset`` and the nominal model each hold the robot at ``closed_loop.x0``
    while the test plant (``system.plant`` with ``plant_args`` replacing keys of
    ``system.plant_args``: e.g. a swinging weight instead of a fixed one) is pushed with
    ``push_impulse`` at ``push_times`` (the plant's ``push``); then every impulse of
    ``impulse_sweep`` is tried the same way.
    """

    dataset: str = MISSING
    plant_args: dict[str, Any] = field(default_factory=dict)
    push_times: list[float] = field(default_factory=lambda: [2.0, 5.0, 8.0, 11.0, 14.0])
    push_impulse: float = 20.0  # N*s
    push_duration: float = 0.1  # s
    duration_s: float = 17.0
    recovery_window_s: float = 1.0  # input asymmetry is measured this long after each push
    impulse_sweep: list[float] = field(default_factory=list)
    models: list[str] = field(default_factory=lambda: ["gp", "nominal"])


@dataclass
class OfflineConfig:
    """Open-loop prediction errors on held-out logs, for ``stage=offline`` (before closing the loop).

    ``files`` are read with ``system.logs``' signal mapping, time and gap settings and plausible
    ranges, resampled onto each scored dataset's period. Each dataset's GP is scored against a
    least-squares affine model fitted on the same training points and against the nominal model
    (``system.model``, if any), H steps open loop for every H of ``horizons`` (stages/offline.py).
    """

    files: list[str] = field(default_factory=list)  # held-out logs (CSV, Parquet, MCAP, ROS 2 bag directories)
    datasets: list[str] = field(default_factory=list)  # fitted datasets to score; empty: every method: logs one
    horizons: list[int] = field(default_factory=lambda: [1, 5, 20])  # steps of open-loop prediction


@dataclass
class RobotConfig:
    """The robot drawn in the rerun recordings (pipeline/robot_description.py): ``urdf`` a URDF
    file (``*.urdf``) or the import path of a function of ``params`` writing the URDF text; the
    pose from the state, by ``pose`` (the import path of a function ``(t, x, state_names, params)
    -> RobotPose``) or by ``base`` (root link's x, y, z [m], roll, pitch, yaw [rad]: a state name
    or a number each) and ``joints`` (URDF joint name: state name)."""

    urdf: str = MISSING
    pose: Optional[str] = None
    base: dict[str, Any] = field(default_factory=dict)
    joints: dict[str, str] = field(default_factory=dict)


@dataclass
class SystemConfig:
    """A robot: its coordinates, its analytic model (if any), its simulator (if any), its data.

    Plug-ins are import paths (pipeline/plugins.py): ``model`` a ControlSystem subclass built
    with ``params``; ``plant`` a Plant subclass built with ``physics_dt``, ``params`` and
    ``plant_args`` as keywords (or ``analytic``: RK4 of the model); ``report`` a module with
    ``build(cfg)``. A robot known only from its logs sets ``model: null``, ``plant: null`` and
    names its coordinates in ``states``, ``inputs`` and ``angle_states``.
    """

    name: str = MISSING  # an identifier ([A-Za-z0-9_-]+): it names the data and report folders
    model: Optional[str] = None  # e.g. pipeline.systems.segway.Segway; null: no nominal model
    params: dict[str, float] = field(default_factory=dict)
    states: Optional[list[str]] = None  # the coordinates, when there is no model (else the model's)
    inputs: Optional[list[str]] = None
    angle_states: Optional[list[str]] = None  # states on which the dynamics are 2π-periodic
    plant: Optional[str] = None  # e.g. pipeline.plants.pybullet_segway.PyBulletSegway | analytic | null
    plant_args: dict[str, Any] = field(default_factory=dict)  # the plant class's own keywords
    sensor_noise_std: list[float] = field(default_factory=list)  # per state: the plant is read with noise
    physics_dt: Optional[float] = None  # s: the plant's step; every hold period must be a multiple
    report: str = "stages.report_generic"  # the report builder: a module with build(cfg)
    # Also fit a GP of the analytic model's residual x_{t+T} − F(x_t, u_t) on every dataset
    # (closed-loop model gp_residual; needs model): learning what the nominal model misses.
    residual_gp: bool = False
    datasets: dict[str, DatasetConfig] = field(default_factory=dict)
    phase: Optional[PhaseConfig] = None
    closed_loop: Optional[ClosedLoopConfig] = None
    logs: Optional[LogsConfig] = None
    twin: Optional[TwinConfig] = None
    robustness: Optional[RobustnessConfig] = None
    offline: Optional[OfflineConfig] = None
    robot: Optional[RobotConfig] = None  # the 3D robot of the recordings; null: paths and goals only


@dataclass
class ModelConfig:
    restarts: int = 5
    max_iter: int = 200
    noise_floor: float = 1e-8
    noise_init: float = 1e-4
    periodic_period: float = 6.283185307179586  # 2π on raw radians
    threads: int = 1
    workers: int = 2  # processes for the independent (output, restart) fits; results do not depend on it
    engine: FitEngine = FitEngine.closed_form  # how each (output, restart) fit runs (pipeline/gp/fit.py)
    affine_ridge: float = 1e-6  # the least-squares baseline's ridge (pipeline.linear_model.fit_affine)
    mean: GPMean = GPMean.constant
    affine_mean_gp: bool = True  # also fit the affine-mean GP (closed-loop model gp_affine) beside each GP
    gp_affine_mean: GPMean = GPMean.affine  # gp_affine's prior mean: affine (weights integrated out) | least_squares
    residual_mean: GPMean = GPMean.affine  # the prior mean of the residual GP (system.residual_gp)
    mean_prior_std: float = 10.0  # b: the affine mean's weights ~ N(0, b² I) on standardised features and targets
    # gp_select (needs affine_mean_gp): gp or gp_affine by the one-step error on the collected rows
    # the clustering left out (pipeline/model_selection.py); with fewer than select_min_left_out
    # of them, by the closed-form leave-one-out error on the training rows (select_loo), else
    # select_fallback.
    gp_select: bool = True
    select_min_left_out: int = 20
    select_loo: bool = True
    select_fallback: SelectFallback = SelectFallback.gp_affine
    # Per mean: every lengthscale in [lo, hi] × its input's training std (hi may be .inf); null:
    # unbounded. Off for constant (today's fits), on for affine and least_squares; see conf/model/gp.yaml.
    lengthscale_bounds: dict[GPMean, Optional[list[float]]] = field(
        default_factory=lambda: {GPMean.constant: None, GPMean.affine: [0.1, math.inf],
                                 GPMean.least_squares: [0.1, 1.0]})
    # Per mean: a log-normal prior on every lengthscale, [median × its input's training std,
    # ln-std] (pipeline/gp/lengthscale_prior.py: a MAP fit); null: none (ML-II, today's fits).
    lengthscale_prior: dict[GPMean, Optional[list[float]]] = field(
        default_factory=lambda: {GPMean.constant: None, GPMean.affine: None, GPMean.least_squares: None})
    # The sparse GP of a dataset with sparse_gp (pipeline/gp/sparse.py): its hyperparameters,
    # L-BFGS iterations on the bound, and how many training inputs its mean and Jacobian are
    # compared at against the exact GP on all points with the same hyperparameters (0: not).
    sparse_hypers: SparseHypers = SparseHypers.bound
    sparse_max_iter: int = 50
    sparse_exact_check: int = 500


def _per_mean_pair(model, node: str, mean: str | None) -> tuple[float, float] | None:
    """``model.<node>[mean]`` (default: the configured ``model.mean``) as two floats, or None."""
    pair = getattr(model, node)[model.mean if mean is None else mean]
    return None if pair is None else (float(pair[0]), float(pair[1]))


def lengthscale_prior(model, mean: str | None = None) -> tuple[float, float] | None:
    """The (median, log_std) ``model.lengthscale_prior`` gives ``mean``, for FitSettings."""
    return _per_mean_pair(model, "lengthscale_prior", mean)


def lengthscale_bounds(model, mean: str | None = None) -> tuple[float, float] | None:
    """The band ``model.lengthscale_bounds`` gives ``mean``, for FitSettings."""
    return _per_mean_pair(model, "lengthscale_bounds", mean)


@dataclass
class QPConfig:
    eps_abs: float = 1e-6
    eps_rel: float = 1e-6
    max_iter: int = 20000
    polish: bool = True
    polish_refine_iter: int = 10
    check_termination: int = 10
    adaptive_rho_interval: int = 25


@dataclass
class TightenedConfig:
    """The uncertainty-aware GP-MPC (the ``<gp model>_tight`` controllers): these state bounds, in
    place of mpc.x_lo / x_hi, tightened at step k of each plan by ``sigmas`` times the GP's
    propagated std σ_k (pipeline/uncertainty.py), soft with ``bound_weight`` (null: hard)."""

    sigmas: float = 2.0
    feedback: bool = True  # σ_k through the plan closed by its LQR gains (false: open loop, as the recording's band)
    x_lo: Optional[list[float]] = None
    x_hi: Optional[list[float]] = None
    bound_weight: float = 1000.0  # soft: hard tightened bounds meet at a point where c·σ_k passes their half-width


@dataclass
class MPCConfig:
    horizon: int = MISSING
    Q: list[float] = MISSING
    R: list[float] = MISSING
    Q_f: list[float] = MISSING
    x_lo: Optional[list[float]] = None
    x_hi: Optional[list[float]] = None
    u_lo: list[float] = MISSING
    u_hi: list[float] = MISSING
    trust_u: Optional[float] = None
    trust_x: Optional[list[float]] = None
    first_step_iterations: int = 1
    candidate: Candidate = Candidate.rollout
    qp_form: QPForm = QPForm.sparse  # sparse: states as variables | condensed: states eliminated
    qp: QPConfig = field(default_factory=QPConfig)
    state_bound_weight: Optional[float] = None  # soft x_lo / x_hi: cost per unit² of violation (null: hard)
    tightened: TightenedConfig = field(default_factory=TightenedConfig)


@dataclass
class PathsConfig:
    data: str = "data"
    reports: str = "reports"
    # Read collected transitions from this data root instead of ``data`` (sweeps sharing one dataset).
    collect_from: Optional[str] = None


@dataclass
class ReportConfig:
    dpi: int = 120
    rerun: bool = True  # also write an .rrd recording of the closed loops (not a DVC output)
    sweep: Optional[str] = None  # directory of a multirun to summarise (seeds, training-set sizes)
    # stage=site: the order of the systems in reports/index.html (the paper's first; any other follows, alphabetically)
    site_order: list[str] = field(default_factory=lambda: ["pendulum", "segway_sim", "segway_hw"])


@dataclass
class AblationsConfig:
    """stage=ablations: the sweeps over seeds it summarises into reports/ablations/."""

    pendulum_curve: str = "data/pendulum_curve"  # the multirun of +experiment=pendulum_data_curve
    pendulum_designs: Optional[str] = "data/pendulum_designs"  # +experiment=pendulum_design_curve; null: left out
    push_sweep: Optional[str] = "data/segway_hw_pushes"  # +experiment=segway_hw_push_seeds; null: left out
    segway_curve: Optional[str] = "data/segway_curve"  # +experiment=segway_goal_curve (k_<K>/seed_<s>); null: left out
    segway_curve_system: str = "segway_sim"  # the system that goal curve ran
    # +experiment=segway_excitation_curve (k_<K>/seed_<s>: the goal curve on a designed excitation's data, set
    # beside segway_curve); null: left out
    segway_excitation: Optional[str] = "data/segway_excitation"
    # +experiment=segway_selection_curve (k_<K>/seed_<s>: the goal curve's data with the K rows chosen by a
    # pilot GP's posterior variance, set beside segway_curve); null: left out
    segway_selection: Optional[str] = "data/segway_selection"
    push_system: str = "segway_hw"  # the system whose push sweep that is (its config's name; any robot with pushes)
    success_target: float = 0.9  # the rate the "smallest reliable n" (and the reliable impulse) must reach


@dataclass
class BenchConfig:
    """The controller-step benchmark (stage=bench): grid of training sizes M and horizons N."""

    M: list[int] = field(default_factory=lambda: [100, 180, 300, 1000])
    N: list[int] = field(default_factory=lambda: [10, 20, 40])
    steps: int = 400  # controller steps timed per (M, N) and QP form (the replayed closed loop has ~400)
    paper_steps: int = 40  # and on the paper's formulation (~100x slower); the ratio uses these states
    fit_M: list[int] = field(default_factory=lambda: [180, 300])
    fit_restarts: int = 3
    threads: int = 1
    fast_form: QPForm = QPForm.condensed  # the QP form of the fast-path columns
    output: str = "reports/bench/bench.json"
    max_input_diff: float = 1e-6  # stage=bench fails when the fast path's first input is further off the reference


@dataclass
class Config:
    stage: StageConfig = field(default_factory=StageConfig)
    system: SystemConfig = field(default_factory=SystemConfig)
    model: ModelConfig = field(default_factory=ModelConfig)
    mpc: MPCConfig = field(default_factory=MPCConfig)
    paths: PathsConfig = field(default_factory=PathsConfig)
    report: ReportConfig = field(default_factory=ReportConfig)
    bench: BenchConfig = field(default_factory=BenchConfig)
    ablations: AblationsConfig = field(default_factory=AblationsConfig)
    seed: int = 0
    workers: int = 2  # forked processes for a stage's independent closed loops (models, impulses); same result for any count
    # stage=all: skip a job whose chain already finished with this same config (its marker,
    # Catalog.chain_finished): rerunning an interrupted sweep with resume=true runs only the rest.
    resume: bool = False


def register_configs() -> None:
    """Register the schema so ``conf/config.yaml`` can list it first in its defaults."""
    ConfigStore.instance().store(name="diffgp_schema", node=Config)


def validate(cfg: DictConfig) -> None:
    """Re-check a composed config against the schema: catches keys force-added with ``+``.

    Raises ``omegaconf.errors.ConfigKeyError`` naming the unknown key.
    """
    OmegaConf.merge(OmegaConf.structured(Config), OmegaConf.to_container(cfg, resolve=False))


# --- checks the types cannot express --------------------------------------------------------
NAME = re.compile(r"[A-Za-z0-9_-]+")  # system and dataset names: they become folder and file names


def check(cfg: DictConfig) -> None:
    """Raise ConfigError ``<key>: <problem>`` at the first value out of its range, of the wrong
    length for the system's nx / nu, off the physics grid, or a name that would leave the data folder.

    A missing mandatory value or a broken interpolation raises OmegaConf's error (it names the key).
    """
    from pipeline.systems import system_coordinates

    c = OmegaConf.to_container(cfg, resolve=True, throw_on_missing=True)
    sc = c["system"]
    _name("system.name", sc["name"])
    coords, model = system_coordinates(sc["model"], sc["params"], sc["states"], sc["inputs"], sc["angle_states"])
    shape = _Shape(coords)
    _plant(sc, model, shape)
    _count("seed", c["seed"], 0)
    _count("workers", c["workers"])
    if StageName.all in c["stage"]["chain"]:
        _fail("stage.chain", "cannot contain 'all'")
    for key in ("data", "reports"):
        if not c["paths"][key]:
            _fail(f"paths.{key}", "is empty")
    datasets = sc["datasets"]
    for name, ds in datasets.items():
        _dataset(f"system.datasets.{name}", name, ds, sc, shape)
        if ds["sparse_gp"] and c["model"]["mean"] != GPMean.constant:
            _fail(f"system.datasets.{name}.sparse_gp", "needs model.mean: constant (the sparse GP starts from "
                                                       "the constant-mean GP's hyperparameters)")
    if sc["phase"] is not None:
        _phase(sc["phase"], datasets, shape)
    if sc["closed_loop"] is not None:
        _closed_loop(sc["closed_loop"], datasets, shape)
        _need_model("system.closed_loop.models", sc["closed_loop"]["models"], model, c["model"], sc,
                    sc["closed_loop"]["dataset"], c["mpc"])
    if sc["logs"] is not None:
        _logs(sc["logs"], shape)
    if sc["offline"] is not None:
        _offline(sc["offline"], sc["logs"], datasets)
    if sc["twin"] is not None:
        _twin(sc["twin"], shape)
    if sc["robustness"] is not None:
        _robustness(sc["robustness"], datasets)
        if sc["plant"] in (None, ANALYTIC_PLANT):
            _fail("system.robustness", f"pushes need a plant class with push(), not '{sc['plant']}'")
        _need_model("system.robustness.models", sc["robustness"]["models"], model, c["model"], sc,
                    sc["robustness"]["dataset"], c["mpc"])
    if sc["robot"] is not None:
        _robot(sc, shape)
    if sc["residual_gp"] and model is None:
        _fail("system.residual_gp", "a residual GP corrects the analytic model, and system.model is null")
    _model(c["model"])
    _mpc(c["mpc"], shape)
    _bench(c["bench"])
    if c["stage"]["name"] == StageName.bench and c["mpc"]["state_bound_weight"] is not None:
        _fail("mpc.state_bound_weight", "stage=bench times every QP form on the same QPs, and only the "
                                        "condensed one takes soft state bounds: set it to null for the bench")
    if not 0 < c["ablations"]["success_target"] <= 1:
        _fail("ablations.success_target", f"{c['ablations']['success_target']} must be in (0, 1]")
    _count("report.dpi", c["report"]["dpi"])


def _robot(system: dict, shape) -> None:
    """The robot resolves: its URDF reads (or its function runs) and its map names its joints and states."""
    from pipeline.robot_description import robot_for

    robot = system["robot"]
    if robot["pose"] is not None and (robot["base"] or robot["joints"]):
        _fail("system.robot", "set either pose (a function) or base and joints (a map of states), not both")
    robot_for(system, shape.states)


class _Shape:
    """The system's coordinate names, for length checks."""

    def __init__(self, system):
        self.states, self.inputs = tuple(system.state_names), tuple(system.input_names)

    def x(self, key, values, lo=None):
        _vector(key, values, self.states, "nx", lo)

    def u(self, key, values, lo=None):
        _vector(key, values, self.inputs, "nu", lo)


def _fail(key: str, problem: str):
    raise ConfigError(f"{key}: {problem}")


def _above(key: str, value, bound: float, strict: bool) -> None:
    ok = value > bound if strict else value >= bound  # False for NaN
    if not ok:
        _fail(key, f"{value} must be {'>' if strict else '>='} {bound}")


def _positive(key: str, value, finite: bool = True) -> None:
    """value > 0 and, unless ``finite`` is False (where inf means "no limit"), finite."""
    _above(key, value, 0, True)
    if finite and not math.isfinite(value):
        _fail(key, f"{value} must be finite")


def _nonneg(key: str, value) -> None:
    _above(key, value, 0, False)
    if not math.isfinite(value):
        _fail(key, f"{value} must be finite")


def _count(key: str, value, least: int = 1) -> None:
    _above(key, value, least, False)


def _optional(check, key: str, value, *args) -> None:
    if value is not None:
        check(key, value, *args)


def _vector(key: str, values, names, what: str, lo=None) -> None:
    """``values`` has one entry per name (``what`` = nx or nu), none NaN, each >= ``lo`` if given."""
    if len(values) != len(names):
        _fail(key, f"has {len(values)} values, the system has {what} = {len(names)} ({', '.join(names)})")
    for i, v in enumerate(values):
        if math.isnan(v):
            _fail(key, f"[{i}] is NaN")
        if lo is not None:
            _above(f"{key}[{i}]", v, lo, False)


def _ordered(key_lo: str, lo, key_hi: str, hi) -> None:
    for i, (a, b) in enumerate(zip(lo, hi)):
        if a > b:
            _fail(f"{key_lo}[{i}]", f"{a} exceeds {key_hi}[{i}] = {b} (need lo <= hi)")


def _names(key: str, values, known, allow_empty: bool = False) -> None:
    if not values and not allow_empty:
        _fail(key, "is empty")
    unknown = [v for v in values if v not in known]
    if unknown:
        _fail(key, f"{unknown} not among {', '.join(known)}")
    if len(set(values)) != len(values):
        _fail(key, f"repeats a name: {list(values)}")


def _name(key: str, value) -> None:
    if not isinstance(value, str) or not NAME.fullmatch(value):
        _fail(key, f"'{value}' is not a name of letters, digits, '_' or '-' (it names folders and files)")


def _on_grid(key: str, seconds: float, physics_dt: float, least: int = 1) -> None:
    """``seconds`` is a whole number (>= ``least``) of physics steps, as the plants step."""
    n = round(seconds / physics_dt)
    if n < least or abs(n * physics_dt - seconds) > 1e-9 * max(1.0, seconds):
        _fail(key, f"{seconds} s is not a multiple of system.physics_dt = {physics_dt} s")


def _relative(key: str, value: str) -> None:
    path = PurePosixPath(value)
    if not value or path.is_absolute() or ".." in path.parts:
        _fail(key, f"'{value}' must be a relative path inside the folder, without '..'")


def _dataset(key: str, name: str, ds: dict, sc: dict, shape: _Shape) -> None:
    from pipeline.clustering import MAX_LINKAGE_ROWS

    _name(key, name)
    _count(f"{key}.n", ds["n"])
    _positive(f"{key}.period", ds["period"])
    if sc["physics_dt"] is not None:
        _on_grid(f"{key}.period", ds["period"], sc["physics_dt"])
    method = ds["method"]
    if method == DatasetMethod.uniform:
        for side in ("low", "high"):
            for part, check in (("state", shape.x), ("input", shape.u)):
                k = f"{part}_{side}"
                if ds[k] is None:
                    _fail(f"{key}.{k}", "is needed by method: uniform")
                check(f"{key}.{k}", ds[k])
        _ordered(f"{key}.state_low", ds["state_low"], f"{key}.state_high", ds["state_high"])
        _ordered(f"{key}.input_low", ds["input_low"], f"{key}.input_high", ds["input_high"])
    if ds["design"] != SampleDesign.uniform and method != DatasetMethod.uniform:
        _fail(f"{key}.design", f"'{ds['design']}' places the points of method: uniform, not of method: {method}")
    if ds["design"] == SampleDesign.variance:
        _count(f"{key}.variance_initial", ds["variance_initial"])
        if ds["variance_initial"] > ds["n"]:
            _fail(f"{key}.variance_initial", f"{ds['variance_initial']} exceeds n = {ds['n']}")
        task = sc["closed_loop"]
        if task is None or task["kind"] != TaskKind.hold:
            _fail(f"{key}.design", "variance needs a hold task in system.closed_loop (the task whose plans it "
                                   "samples along, imagined from x0)")
        if task["dataset"] != name:
            _fail(f"{key}.design", f"variance samples along the plans of the MPC of closed_loop.dataset "
                                   f"'{task['dataset']}', not of '{name}'")
        if ds["variance_rollout_s"] is not None:
            _positive(f"{key}.variance_rollout_s", ds["variance_rollout_s"])
    if method == DatasetMethod.mpc_task and sc["closed_loop"] is None:
        _fail(f"{key}.method", "mpc_task needs system.closed_loop (the task the MPC does)")
    if method == DatasetMethod.logs and sc["logs"] is None:
        _fail(f"{key}.method", "logs needs system.logs")
    _optional(shape.u, f"{key}.exploration_std", ds["exploration_std"], 0)
    if ds["exploration_correlation_s"] is not None:
        _positive(f"{key}.exploration_correlation_s", ds["exploration_correlation_s"])
        if method != DatasetMethod.mpc_task or not any(v > 0 for v in ds["exploration_std"] or []):
            _fail(f"{key}.exploration_correlation_s", "shapes the exploration noise of method: mpc_task "
                                                      "(with a non-zero exploration_std)")
    _names(f"{key}.gp_inputs", ds["gp_inputs"], shape.states + shape.inputs)
    if ds["gp_outputs"] is not None:
        _names(f"{key}.gp_outputs", ds["gp_outputs"], shape.states)
    if ds["sparse_gp"] and ds["cluster"] != ClusterMethod.agglomerative:
        _fail(f"{key}.sparse_gp", "needs cluster: agglomerative (the rows it keeps are the inducing points)")
    if ds["cluster"] in (ClusterMethod.agglomerative, ClusterMethod.variance):
        method = ds["cluster"]
        counts = [("n_clusters", ds["n_clusters"])]
        if method == ClusterMethod.variance:
            counts.append(("variance_pilot", ds["variance_pilot"]))
        for what, k in counts:
            if k is None:
                _fail(f"{key}.{what}", f"is needed by cluster: {method}")
            _count(f"{key}.{what}", k)
            if k > min(ds["n"], MAX_LINKAGE_ROWS):
                _fail(f"{key}.{what}", f"{k} exceeds n = {ds['n']} or the clustering's row limit "
                                       f"{MAX_LINKAGE_ROWS} (pipeline.clustering.MAX_LINKAGE_ROWS)")


def _dataset_ref(key: str, name: str, datasets: dict) -> None:
    if name not in datasets:
        _fail(key, f"no dataset '{name}' (has: {', '.join(datasets)})")


def _phase(ph: dict, datasets: dict, shape: _Shape) -> None:
    _dataset_ref("system.phase.dataset", ph["dataset"], datasets)
    _count("system.phase.grid", ph["grid"])
    shape.x("system.phase.low", ph["low"])
    shape.x("system.phase.high", ph["high"])
    _ordered("system.phase.low", ph["low"], "system.phase.high", ph["high"])
    shape.u("system.phase.input", ph["input"])
    if len(shape.states) != 2:
        _fail("system.phase", f"a phase plot needs two states, the system has {len(shape.states)}")


def _models(key: str, models) -> None:
    _names(key, [str(m).lower() for m in models], MODEL_NAMES)


def _goals(key: str, goals) -> None:
    for i, goal in enumerate(goals):
        if len(goal) != 2:
            _fail(f"{key}[{i}]", f"{list(goal)} is not an (X, Y) pair")


def _closed_loop(cl: dict, datasets: dict, shape: _Shape) -> None:
    k = "system.closed_loop"
    _dataset_ref(f"{k}.dataset", cl["dataset"], datasets)
    shape.x(f"{k}.x0", cl["x0"])
    shape.x(f"{k}.target", cl["target"])
    _positive(f"{k}.duration_s", cl["duration_s"])
    _optional(shape.x, f"{k}.tolerance", cl["tolerance"], 0)
    if cl["kind"] not in set(TaskKind) and "." not in cl["kind"].strip(". "):
        _fail(f"{k}.kind", f"'{cl['kind']}' is neither {' | '.join(TaskKind)} nor the import path of a "
                           "pipeline.tasks.Task subclass (package.module.Class)")
    if cl["task_args"] and cl["kind"] in set(TaskKind):
        _fail(f"{k}.task_args", f"{sorted(cl['task_args'])}: kind {cl['kind']} takes none (a plug-in task does)")
    if cl["kind"] == TaskKind.hold and cl["tolerance"] is None:
        _fail(f"{k}.tolerance", "is needed by kind: hold")
    if cl["kind"] == TaskKind.goals:
        if not cl["goals"]:
            _fail(f"{k}.goals", "is needed by kind: goals")
        if len(cl["position"]) != 2 or not set(cl["position"]) <= set(shape.states):
            _fail(f"{k}.position", f"{cl['position']} are not two states of the system ({', '.join(shape.states)})")
    if cl["pitch"] is not None and cl["pitch"] not in shape.states:
        _fail(f"{k}.pitch", f"'{cl['pitch']}' is not a state of the system ({', '.join(shape.states)})")
    _goals(f"{k}.goals", cl["goals"] or [])
    _positive(f"{k}.goal_radius", cl["goal_radius"])
    for key in ("goal_lookahead", "fall_pitch_limit", "final_radius"):
        _optional(_positive, f"{k}.{key}", cl[key])
    _models(f"{k}.models", cl["models"])
    _count(f"{k}.true_model_substeps", cl["true_model_substeps"])


def _logs(lg: dict, shape: _Shape) -> None:
    k = "system.logs"
    coords = shape.states + shape.inputs
    for i, f in enumerate(lg["files"]):
        if not f:
            _fail(f"{k}.files[{i}]", "is empty")
    _positive(f"{k}.time_scale", lg["time_scale"])
    _nonneg(f"{k}.command_latency_s", lg["command_latency_s"])
    _positive(f"{k}.split_gap_s", lg["split_gap_s"])
    if not lg["max_gap_s"] >= lg["split_gap_s"]:
        _fail(f"{k}.max_gap_s", f"{lg['max_gap_s']} is below split_gap_s = {lg['split_gap_s']}")
    _names(f"{k}.signals", list(lg["signals"]), coords, allow_empty=True)
    for name, sig in lg["signals"].items():
        if not (math.isfinite(sig["scale"]) and sig["scale"] != 0):
            _fail(f"{k}.signals.{name}.scale", f"{sig['scale']} is not a finite non-zero factor")
        _optional(_nonneg, f"{k}.signals.{name}.index", sig["index"])
    _names(f"{k}.plausible", list(lg["plausible"]), coords, allow_empty=True)
    for name, bounds in lg["plausible"].items():
        if len(bounds) != 2 or not bounds[0] <= bounds[1]:
            _fail(f"{k}.plausible.{name}", f"{bounds} is not a [lo, hi] pair with lo <= hi")


def _offline(off: dict, logs: dict | None, datasets: dict) -> None:
    k = "system.offline"
    if logs is None:
        _fail(k, "reads its held-out logs with system.logs' signal mapping, which is null")
    if not off["files"]:
        _fail(f"{k}.files", "is empty (name the held-out logs)")
    for i, f in enumerate(off["files"]):
        if not f:
            _fail(f"{k}.files[{i}]", "is empty")
    for i, name in enumerate(off["datasets"]):
        _dataset_ref(f"{k}.datasets[{i}]", name, datasets)
    if len(set(off["datasets"])) != len(off["datasets"]):
        _fail(f"{k}.datasets", f"repeats a name: {off['datasets']}")
    if not off["datasets"] and not any(ds["method"] == DatasetMethod.logs for ds in datasets.values()):
        _fail(f"{k}.datasets", "is empty and no dataset has method: logs (name the datasets to score)")
    if not off["horizons"]:
        _fail(f"{k}.horizons", "is empty")
    for i, h in enumerate(off["horizons"]):
        _count(f"{k}.horizons[{i}]", h)
    if len(set(off["horizons"])) != len(off["horizons"]):
        _fail(f"{k}.horizons", f"repeats a horizon: {off['horizons']}")


def _plant(sc: dict, model, shape: _Shape) -> None:
    """``system.plant``: analytic (needs the model), the import path of a Plant class, or null
    (then nothing can be simulated). The class itself is imported (a simulator may be slow to
    load) and its keywords checked when a stage builds the plant (stages.factories.make_plant)."""
    plant, k = sc["plant"], "system"
    if sc["physics_dt"] is not None:
        _positive(f"{k}.physics_dt", sc["physics_dt"])
    if sc["sensor_noise_std"]:
        shape.x(f"{k}.sensor_noise_std", sc["sensor_noise_std"], 0)
    if plant is None:
        simulated = [n for n, ds in sc["datasets"].items() if ds["method"] != DatasetMethod.logs]
        if simulated:
            _fail(f"{k}.plant", f"is null (no simulator), but datasets {simulated} are simulated (method "
                                "uniform / mpc_task): name a plant, or ingest logs (method: logs)")
        return
    if sc["physics_dt"] is None:
        _fail(f"{k}.physics_dt", f"is needed by the plant '{plant}'")
    if plant == ANALYTIC_PLANT:
        if model is None:
            _fail(f"{k}.plant", "analytic integrates system.model, which is null")
        if sc["plant_args"]:
            _fail(f"{k}.plant_args", f"{sorted(sc['plant_args'])}: the analytic plant takes none")
        return
    if "." not in plant:
        _fail(f"{k}.plant", f"'{plant}' is neither '{ANALYTIC_PLANT}' nor an import path (package.module.Class)")


def _need_model(key: str, models, model, fit: dict, sc: dict, dataset: str, mpc: dict) -> None:
    """The analytic model names (true, nominal) need system.model; gp_affine needs
    model.affine_mean_gp, gp_residual system.residual_gp and gp_sparse the dataset's sparse_gp
    (the fit stage writes them only then); a ``_tight`` name needs mpc.tightened's bounds and what
    its base name needs."""
    names = [str(m).lower() for m in models]
    tight = [m for m in names if tightened_base(m)]
    if tight:
        if mpc["tightened"]["x_lo"] is None and mpc["tightened"]["x_hi"] is None:
            _fail(key, f"{tight} need mpc.tightened.x_lo or x_hi (the state bounds they tighten)")
        if mpc["qp_form"] != QPForm.condensed:
            _fail(key, f"{tight}: soft bounds (mpc.tightened.bound_weight) need mpc.qp_form: condensed")
        if mpc["trust_x"] is not None:
            _fail(key, f"{tight}: their soft bounds would soften the state trust region too (mpc.trust_x)")
    names = [tightened_base(m) or m for m in names]
    analytic = [m for m in names if m in ("true", "nominal")]
    if analytic and model is None:
        _fail(key, f"{analytic} need system.model (the analytic model), which is null")
    if "gp_affine" in names and not fit["affine_mean_gp"]:
        _fail(key, "gp_affine needs model.affine_mean_gp=true (the fit stage fits it only then)")
    if "gp_select" in names and not (fit["gp_select"] and fit["affine_mean_gp"]):
        _fail(key, "gp_select needs model.gp_select=true and model.affine_mean_gp=true (the fit stage writes it only then)")
    if "gp_residual" in names and not sc["residual_gp"]:
        _fail(key, "gp_residual needs system.residual_gp=true (the fit stage fits it only then)")
    if "gp_sparse" in names and not sc["datasets"][dataset]["sparse_gp"]:
        _fail(key, f"gp_sparse needs system.datasets.{dataset}.sparse_gp=true (the fit stage fits it only then)")


def _twin(tw: dict, shape: _Shape) -> None:
    k = "system.twin"
    _positive(f"{k}.log_duration_s", tw["log_duration_s"])
    _goals(f"{k}.log_goals", tw["log_goals"])
    if tw["exploration_std"]:
        shape.u(f"{k}.exploration_std", tw["exploration_std"], 0)
    _nonneg(f"{k}.command_latency_s", tw["command_latency_s"])
    for i, out in enumerate(tw["outputs"]):
        _relative(f"{k}.outputs[{i}]", out)
    if len(set(tw["outputs"])) != len(tw["outputs"]):
        _fail(f"{k}.outputs", f"repeats a path: {tw['outputs']}")


def _robustness(rb: dict, datasets: dict) -> None:
    k = "system.robustness"
    _dataset_ref(f"{k}.dataset", rb["dataset"], datasets)
    for i, t in enumerate(rb["push_times"]):
        _nonneg(f"{k}.push_times[{i}]", t)
    _nonneg(f"{k}.push_impulse", rb["push_impulse"])
    for key in ("push_duration", "duration_s", "recovery_window_s"):
        _positive(f"{k}.{key}", rb[key])
    for i, impulse in enumerate(rb["impulse_sweep"]):
        _nonneg(f"{k}.impulse_sweep[{i}]", impulse)
    _models(f"{k}.models", rb["models"])


def _model(m: dict) -> None:
    for key in ("restarts", "max_iter", "threads", "workers", "sparse_max_iter"):
        _count(f"model.{key}", m[key])
    _count("model.sparse_exact_check", m["sparse_exact_check"], 0)
    _count("model.select_min_left_out", m["select_min_left_out"], 1)
    for key in ("noise_floor", "noise_init", "periodic_period"):
        _positive(f"model.{key}", m[key])
    _nonneg("model.affine_ridge", m["affine_ridge"])
    if m["gp_affine_mean"] == GPMean.constant:
        _fail("model.gp_affine_mean", "is the prior mean of the affine-mean GP: affine | least_squares, not constant")
    for node, names in (("lengthscale_bounds", "[lo, hi]"), ("lengthscale_prior", "[median, log_std]")):
        for mean, pair in m[node].items():  # per prior mean: null or two numbers
            key = f"model.{node}.{mean}"
            if pair is None:
                continue
            if len(pair) != 2:
                _fail(key, f"has {len(pair)} values, need {names}")
            _positive(f"{key}[0]", pair[0])
            if node == "lengthscale_bounds":
                _above(f"{key}[1]", pair[1], pair[0], True)
            else:
                _positive(f"{key}[1]", pair[1])


def _mpc(m: dict, shape: _Shape) -> None:
    _count("mpc.horizon", m["horizon"])
    shape.x("mpc.Q", m["Q"], 0)
    shape.u("mpc.R", m["R"], 0)
    shape.x("mpc.Q_f", m["Q_f"], 0)
    for side in ("lo", "hi"):
        _optional(shape.x, f"mpc.x_{side}", m[f"x_{side}"])
        shape.u(f"mpc.u_{side}", m[f"u_{side}"])
    if m["x_lo"] is not None and m["x_hi"] is not None:
        _ordered("mpc.x_lo", m["x_lo"], "mpc.x_hi", m["x_hi"])
    _ordered("mpc.u_lo", m["u_lo"], "mpc.u_hi", m["u_hi"])
    _optional(_positive, "mpc.trust_u", m["trust_u"], False)
    if m["trust_x"] is not None:
        shape.x("mpc.trust_x", m["trust_x"])
        for i, v in enumerate(m["trust_x"]):
            _positive(f"mpc.trust_x[{i}]", v, False)
    _count("mpc.first_step_iterations", m["first_step_iterations"])
    qp = m["qp"]
    for key in ("eps_abs", "eps_rel", "polish_refine_iter", "check_termination", "adaptive_rho_interval"):
        _nonneg(f"mpc.qp.{key}", qp[key])
    _count("mpc.qp.max_iter", qp["max_iter"])
    _optional(_positive, "mpc.state_bound_weight", m["state_bound_weight"], False)
    t = m["tightened"]
    _nonneg("mpc.tightened.sigmas", t["sigmas"])
    for side in ("lo", "hi"):
        _optional(shape.x, f"mpc.tightened.x_{side}", t[f"x_{side}"])
    if t["x_lo"] is not None and t["x_hi"] is not None:
        _ordered("mpc.tightened.x_lo", t["x_lo"], "mpc.tightened.x_hi", t["x_hi"])
    _positive("mpc.tightened.bound_weight", t["bound_weight"])
    if m["state_bound_weight"] is not None:
        if m["qp_form"] != QPForm.condensed:
            _fail("mpc.state_bound_weight", "soft state bounds need mpc.qp_form: condensed")
        if m["trust_x"] is not None:
            _fail("mpc.state_bound_weight", "would soften the state trust region too (mpc.trust_x): "
                                            "set one of them")


def _bench(b: dict) -> None:
    for key in ("M", "N", "fit_M"):
        if not b[key]:
            _fail(f"bench.{key}", "is empty")
        for i, v in enumerate(b[key]):
            _count(f"bench.{key}[{i}]", v)
    for key in ("steps", "paper_steps", "fit_restarts", "threads"):
        _count(f"bench.{key}", b[key])
    _nonneg("bench.max_input_diff", b["max_input_diff"])
