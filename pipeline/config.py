"""Structured config schema: Hydra validates every YAML file and override against it.

An unknown or misspelled key anywhere (file or command line) is a composition error.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Optional

from hydra.core.config_store import ConfigStore
from omegaconf import MISSING, DictConfig, OmegaConf


@dataclass
class StageConfig:
    name: str = MISSING
    description: str = ""
    # Stages the in-process chain runs (stage=all), in order.
    chain: list[str] = field(default_factory=list)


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
    split_gap_s: float = 0.2  # a longer gap between samples splits the log into segments
    max_gap_s: float = 2.0  # a longer gap is an error
    plausible: dict[str, list[float]] = field(default_factory=dict)  # signal -> [lo, hi]


@dataclass
class DatasetConfig:
    """One training set of ``n`` transitions of one hold ``period``.

    ``method: uniform`` draws (x, u) uniformly from the boxes; ``method: mpc_task`` records the
    nominal-model MPC doing the system's closed-loop task, with Gaussian input noise of
    ``exploration_std`` (clipped to the MPC's input bounds); ``method: logs`` is filled by
    ``stage=ingest`` from ``system.logs`` (then ``n`` is the most transitions kept).
    """

    n: int = MISSING
    period: float = MISSING
    method: str = "uniform"
    state_low: Optional[list[float]] = None
    state_high: Optional[list[float]] = None
    input_low: Optional[list[float]] = None
    input_high: Optional[list[float]] = None
    exploration_std: Optional[list[float]] = None
    gp_inputs: list[str] = MISSING  # names of the [x; u] coordinates the GP sees
    # States the GP learns (default: all). The others must be planar kinematics (X, Y).
    gp_outputs: Optional[list[str]] = None
    cluster: str = "passthrough"  # passthrough | agglomerative
    n_clusters: Optional[int] = None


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
    ``kind: goals``: the reference is ``target`` with (X, Y) replaced by the current goal; the
    next goal once within ``goal_radius`` of it; a fall (|ψ − target_ψ| > ``fall_pitch_limit``
    or the body touching the ground) ends the run.
    """

    dataset: str = MISSING
    x0: list[float] = MISSING
    duration_s: float = MISSING
    target: list[float] = MISSING
    kind: str = "hold"
    tolerance: Optional[list[float]] = None
    goals: Optional[list[list[float]]] = None
    goal_radius: float = 1.0
    goal_lookahead: Optional[float] = None  # m: track a carrot at most this far toward the goal
    fall_pitch_limit: Optional[float] = None
    stop_at_last_goal: bool = True  # False: keep holding the last goal until duration_s
    final_radius: Optional[float] = None  # success also needs the end within this of the last goal
    models: list[str] = field(default_factory=lambda: ["gp", "true"])
    true_model_substeps: int = 5


@dataclass
class TwinConfig:
    """The simulated twin of a robot (what it carries, how it senses and acts) and its logger.

    Applies to the plant of every stage of the system; ``stage=twin_logs`` records the
    nominal MPC doing ``closed_loop`` (goals cycled) with it and writes the logs of ``logs``.
    """

    payload_mass: float = 0.0  # kg, unmodelled
    payload_offset: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])  # body frame from the axle, m
    payload_swing: bool = False  # True: hangs on a passive joint about the wheel axis
    payload_arm: float = 0.0  # m, pendulum arm when swinging
    actuation_delay: float = 0.0  # s
    noise_std: list[float] = field(default_factory=list)  # per state, sensor noise (empty: none)
    log_duration_s: float = 60.0
    log_goals: list[list[float]] = field(default_factory=list)  # goals driven (cycled) while logging
    exploration_std: list[float] = field(default_factory=list)
    command_latency_s: float = 0.002  # commands are stamped this long after the state they answer
    outputs: list[str] = field(default_factory=list)  # log files to write (.csv, .mcap, bag directory)


@dataclass
class RobustnessConfig:
    """Pushes under an unmodelled swinging weight (paper Figs. 6-7), for ``stage=robustness``.

    The GP of ``dataset`` and the nominal model each hold the robot at ``closed_loop.x0``
    while the test plant (the twin with this payload instead of its own) is pushed
    perpendicular to the wheel axis at ``push_times`` with ``push_impulse``; then every
    impulse of ``impulse_sweep`` is tried the same way.
    """

    dataset: str = MISSING
    payload_mass: float = 4.0
    payload_offset: list[float] = field(default_factory=lambda: [0.0, 0.2, 0.5])
    payload_swing: bool = True
    payload_arm: float = 0.3
    push_times: list[float] = field(default_factory=lambda: [2.0, 5.0, 8.0, 11.0, 14.0])
    push_impulse: float = 20.0  # N*s
    push_duration: float = 0.1  # s
    duration_s: float = 17.0
    recovery_window_s: float = 1.0  # input asymmetry is measured this long after each push
    impulse_sweep: list[float] = field(default_factory=list)
    models: list[str] = field(default_factory=lambda: ["gp", "nominal"])


@dataclass
class SystemConfig:
    name: str = MISSING
    model: str = MISSING  # analytic model class (pipeline.systems.SYSTEMS)
    plant: str = "pybullet"  # pybullet | analytic
    physics_dt: float = MISSING
    params: dict[str, float] = field(default_factory=dict)
    datasets: dict[str, DatasetConfig] = field(default_factory=dict)
    phase: Optional[PhaseConfig] = None
    closed_loop: Optional[ClosedLoopConfig] = None
    logs: Optional[LogsConfig] = None
    twin: Optional[TwinConfig] = None
    robustness: Optional[RobustnessConfig] = None


@dataclass
class ModelConfig:
    restarts: int = 5
    max_iter: int = 200
    noise_floor: float = 1e-8
    noise_init: float = 1e-4
    periodic_period: float = 6.283185307179586  # 2π on raw radians
    threads: int = 1
    workers: int = 2  # processes for the independent (output, restart) fits; results do not depend on it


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
    candidate: str = "rollout"
    qp_form: str = "sparse"  # sparse: states as variables | condensed: states eliminated
    qp: QPConfig = field(default_factory=QPConfig)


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
    fast_form: str = "condensed"  # the QP form of the fast-path columns (pipeline.mpc.controller.QP_FORMS)
    output: str = "reports/bench/bench.json"


@dataclass
class Config:
    stage: StageConfig = field(default_factory=StageConfig)
    system: SystemConfig = field(default_factory=SystemConfig)
    model: ModelConfig = field(default_factory=ModelConfig)
    mpc: MPCConfig = field(default_factory=MPCConfig)
    paths: PathsConfig = field(default_factory=PathsConfig)
    report: ReportConfig = field(default_factory=ReportConfig)
    bench: BenchConfig = field(default_factory=BenchConfig)
    seed: int = 0


def register_configs() -> None:
    """Register the schema so ``conf/config.yaml`` can list it first in its defaults."""
    ConfigStore.instance().store(name="diffgp_schema", node=Config)


def validate(cfg: DictConfig) -> None:
    """Re-check a composed config against the schema: catches keys force-added with ``+``.

    Raises ``omegaconf.errors.ConfigKeyError`` naming the unknown key.
    """
    OmegaConf.merge(OmegaConf.structured(Config), OmegaConf.to_container(cfg, resolve=False))
