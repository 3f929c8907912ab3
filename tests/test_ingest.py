"""ingest: robot logs (CSV, Parquet, MCAP, ROS 2 bag) → transitions.

1. Bad inputs through the real CLI: exit 2, one ``error:`` line naming the file, the field/row
   and the problem; nothing written under ``paths.data``; the log byte-identical afterwards.
2. Round trips: simulated segway transitions → writers → readers + resampling (and the stage
   through the CLI for a bag) → the same transitions, with the heading wrapped at ±π in the log.
3. Irregular rates: jittered state samples, 20 Hz commands, latency, gaps that split the log.
4. The committed twin logs: the CSV and the bag of one run ingest to the same transitions.
5. Commands averaged or held (``logs.commands``): closed forms, the latency shift, averaging
   equal to holding at the control rate, the rates in the summary and the meta, an exact model.

The CLI runs (~2.5 s each, mostly imports) start together in a small thread pool the first time
a test needs one, so the module stays well under a minute.
"""

from __future__ import annotations

import functools
import hashlib
import json
import logging
import math
import shutil
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import polars as pl
import pytest
import scipy.linalg

from conftest import ROOT, MainResult, compose_config, csv_lines, run_main, segway, set_csv_cell

from pipeline import artifacts
from pipeline.logs.readers import SignalSource, read_signals
from pipeline.logs.resample import resample_transitions
from pipeline.logs.signals import LogError
from pipeline.logs.writers import INPUT_TOPIC, STATE_TOPIC, write_csv, write_mcap_json, write_rosbag2

STATES = ("X", "Y", "theta", "v", "theta_dot", "psi", "psi_dot")
INPUTS = ("u_left", "u_right")
TH = STATES.index("theta")
T = 0.05  # the move_forward period of conf/system/segway_hw.yaml
DATASET = "move_forward"
TWIN_LOGS = ROOT / "data" / "segway_hw" / "logs"


# --- the segway_hw log config ----------------------------------------------------------------
@dataclass(frozen=True)
class LogConf:
    mapping: dict
    plausible: dict
    latency: float
    split_gap: float
    max_gap: float
    period: float
    datasets: tuple[str, ...]  # every dataset with method: logs (the stage writes each)


@functools.lru_cache(maxsize=1)
def hw() -> LogConf:
    """``system.logs`` of the composed ``system=segway_hw`` (what the stage uses)."""
    from omegaconf import OmegaConf

    with compose_config(["stage=ingest", "system=segway_hw"]) as cfg:
        logs = OmegaConf.to_container(cfg.system.logs, resolve=True)
        period = float(cfg.system.datasets[DATASET].period)
        datasets = tuple(n for n in cfg.system.datasets if cfg.system.datasets[n].method == "logs")
    return LogConf(mapping={n: SignalSource(**logs["signals"][n]) for n in STATES + INPUTS},
                   plausible={n: tuple(v) for n, v in logs["plausible"].items()},
                   latency=float(logs["command_latency_s"]), split_gap=float(logs["split_gap_s"]),
                   max_gap=float(logs["max_gap_s"]), period=period,
                   datasets=datasets)


def test_log_config_is_what_these_tests_assume():
    c = hw()
    assert c.period == T and DATASET in c.datasets
    assert 0.002 < c.latency < T  # covers the twin's 2 ms command stamps, less than a period
    assert T < c.split_gap < c.max_gap
    assert c.plausible["psi"][1] < 1.6 and c.plausible["psi"][0] < 0.138 < c.plausible["psi"][1]


def heading_rate() -> dict[str, float]:
    """The angle the stage checks for jumps and its plausible rate (theta_dot's bound), as the stage does."""
    return {"theta": max(map(abs, hw().plausible["theta_dot"]))}


def ingest(path: Path, latency: float | None = None, commands: str = "average"):
    """read_signals + resample_transitions with the segway_hw settings: (x, u, x_next, segment, t0)."""
    c = hw()
    signals = read_signals(path, c.mapping, plausible=c.plausible, angles=heading_rate())
    return resample_transitions(signals, STATES, INPUTS, c.period, c.split_gap, c.max_gap, ("theta",),
                                source=str(path), command_latency=c.latency if latency is None else latency,
                                commands=commands)


# --- simulated segway logs --------------------------------------------------------------------
@functools.lru_cache(maxsize=1)
def _lqr():
    """Discrete LQR on [v, θ̇, ψ, ψ̇] for the model's RK4 map at T (X, Y, θ left free)."""
    from pipeline.dynamics import SystemDynamics

    model = segway()
    dyn = SystemDynamics(model, T)
    x_eq = np.array([0.0, 0.0, 0.0, 0.0, 0.0, model.psi_eq, 0.0])
    A, B, _ = dyn.affine(x_eq[None], np.zeros((1, 2)))
    idx = [3, 4, 5, 6]
    Ar, Br = A[0][np.ix_(idx, idx)], B[0][idx]
    P = scipy.linalg.solve_discrete_are(Ar, Br, np.diag([10.0, 1.0, 10.0, 1.0]), np.eye(2))
    K = np.linalg.solve(np.eye(2) + Br.T @ P @ Br, Br.T @ P @ Ar)
    assert np.abs(np.linalg.eigvals(Ar - Br @ K)).max() < 0.99
    return dyn, K, idx, model.psi_eq


@functools.lru_cache(maxsize=4)
def _rollout(theta0: float, yaw_rate: float, n: int, seed: int):
    dyn, K, idx, psi_eq = _lqr()
    rng = np.random.default_rng(seed)
    ref = np.array([0.1, yaw_rate, psi_eq, 0.0])
    x = np.array([0.0, 0.0, theta0, 0.0, yaw_rate, psi_eq, 0.0])
    xs, us = [x], []
    for _ in range(n):
        u = -K @ (x[idx] - ref) + rng.normal(0.0, 0.3, 2)  # exploration noise, as the twin
        x = dyn.predict(x, u)[0]
        xs.append(x)
        us.append(u)
    return np.array(xs), np.array(us)


@dataclass
class Log:
    """States at t_k = kT (k = 0..n), the command u_k held over [t_k, t_{k+1}) stamped t_k + offset."""

    t_state: np.ndarray
    states: np.ndarray  # continuous heading (the simulation's)
    t_cmd: np.ndarray
    cmds: np.ndarray

    @property
    def n(self) -> int:
        return len(self.cmds)

    def logged_states(self, wrap: bool) -> np.ndarray:
        s = self.states.copy()
        if wrap:
            s[:, TH] = np.remainder(s[:, TH] + np.pi, 2 * np.pi) - np.pi
        return s


def simulated_log(theta0=0.2, yaw_rate=0.1, n=100, cmd_offset=0.002, seed=0) -> Log:
    """``n`` steps (n/20 s) of the LQR-balanced model segway near ψ_eq ≈ 0.138, small v."""
    xs, us = _rollout(float(theta0), float(yaw_rate), n, seed)
    t = np.arange(n + 1) * T
    return Log(t, xs.copy(), t[:-1] + cmd_offset, us.copy())


def wide_table(signals: dict[str, tuple[np.ndarray, np.ndarray]]) -> tuple[np.ndarray, dict]:
    """One row per distinct time stamp; NaN (written empty) where a signal has no sample."""
    t_all = np.unique(np.concatenate([t for t, _ in signals.values()]))
    cols = {}
    for name, (t, v) in signals.items():
        col = np.full(t_all.size, np.nan)
        col[np.searchsorted(t_all, t)] = v
        cols[name] = col
    return t_all, cols


def log_signals(log: Log, wrap: bool = False) -> dict:
    s = log.logged_states(wrap)
    out = {n: (log.t_state, s[:, i]) for i, n in enumerate(STATES)}
    out.update({n: (log.t_cmd, log.cmds[:, i]) for i, n in enumerate(INPUTS)})
    return out


def write_table(path: Path, signals: dict) -> Path:
    t, cols = wide_table(signals)
    if path.suffix == ".csv":
        write_csv(path, t, cols)
    else:
        pl.DataFrame({"t": t, **cols}).fill_nan(None).write_parquet(path)
    return path


def write_log(path: Path, log: Log, wrap: bool = False) -> Path:
    """``log`` in the format named by ``path`` (.csv, .parquet, .mcap, else a ROS 2 bag)."""
    if path.suffix in (".csv", ".parquet"):
        return write_table(path, log_signals(log, wrap))
    meta = {"source": "tests/test_ingest.py (model segway)"}
    writer = write_mcap_json if path.suffix == ".mcap" else write_rosbag2
    writer(path, log.t_state, log.logged_states(wrap), log.t_cmd, log.cmds, meta)
    return path


def _bag_without_cmd_topic(path: Path, log: Log) -> None:
    """A ROS 2 bag that recorded /segway/state only (no /segway/cmd connection at all)."""
    from rosbags.rosbag2 import Writer
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_HUMBLE)
    Array = store.types["std_msgs/msg/Float64MultiArray"]
    Layout = store.types["std_msgs/msg/MultiArrayLayout"]
    with Writer(path, version=8) as writer:
        conn = writer.add_connection(STATE_TOPIC, Array.__msgtype__, typestore=store)
        for ti, row in zip(log.t_state, log.states):
            msg = Array(layout=Layout(dim=[], data_offset=0), data=np.asarray(row, dtype=np.float64))
            writer.write(conn, int(round(ti * 1e9)), store.serialize_cdr(msg, Array.__msgtype__))


def snapshot(root: Path) -> dict[str, str | None]:
    """Every entry under ``root``: sha256 of files, None for directories."""
    if not root.exists():
        return {}
    if root.is_file():
        return {root.name: hashlib.sha256(root.read_bytes()).hexdigest()}
    return {p.relative_to(root).as_posix(): (hashlib.sha256(p.read_bytes()).hexdigest() if p.is_file() else None)
            for p in sorted(root.rglob("*"))}


# --- the good CSV of the bad cases and its edits ----------------------------------------------
# simulated_log() with commands 2 ms after states, written as the twin does: data row 2k is the
# state at t_k = kT, row 2k + 1 the command u_k (t_k + 0.002), row 2n the last state.
def good_csv(path: Path) -> Path:
    return write_log(path, simulated_log())


@dataclass
class Case:
    log: Path
    keywords: tuple[str, ...] = ()  # all must appear (case-insensitive) in the error line
    overrides: tuple[str, ...] = ()  # extra config overrides of the run


CLI_CASES: dict[str, Callable[[Path], Case]] = {}


def cli_case(fn):
    CLI_CASES[fn.__name__.removeprefix("case_")] = fn
    return fn


@cli_case
def case_missing_column(d):
    p = good_csv(d / "log.csv")
    pl.read_csv(p).drop("psi_dot").write_csv(p)
    return Case(p, ("missing column", "'psi_dot'"))


@cli_case
def case_nan_value(d):
    p = good_csv(d / "log.csv")
    set_csv_cell(p, 8, "psi", "NaN")  # the state at t = 0.2 s
    return Case(p, ("psi row 8", "nan", "not finite"))


@cli_case
def case_inf_value(d):
    p = good_csv(d / "log.csv")
    set_csv_cell(p, 12, "psi_dot", "inf")
    return Case(p, ("psi_dot row 12", "inf", "not finite"))


@cli_case
def case_non_monotonic_timestamps(d):
    p = good_csv(d / "log.csv")
    set_csv_cell(p, 20, "t", "0.43")  # the state of t = 0.5 s stamped before the one of 0.45 s (row 18)
    return Case(p, ("X row 20", "0.43", "goes back", "0.45", "increase"))


@cli_case
def case_duplicate_timestamps(d):
    p = good_csv(d / "log.csv")
    lines = csv_lines(p)
    lines.insert(22, lines[21])  # the state row 20 (t = 0.5 s) logged twice: rows 20 and 21
    p.write_text("".join(lines))
    return Case(p, ("X row 21", "duplicate timestamp", "0.5"))


@cli_case
def case_empty_file(d):
    p = d / "log.csv"
    p.write_bytes(b"")
    return Case(p, ("empty file",))


@cli_case
def case_header_only(d):
    p = good_csv(d / "log.csv")
    p.write_text(csv_lines(p)[0])
    return Case(p, ("no rows",))


@cli_case
def case_truncated_csv(d):
    p = good_csv(d / "log.csv")
    text = p.read_text()
    start = text.index("\n" + csv_lines(p)[151]) + 1  # the state row 150 (t = 3.75 s)
    cut = start + [i for i, ch in enumerate(text[start:]) if ch == ","][3] + 4  # inside its 5th cell
    p.write_text(text[:cut])
    return Case(p, ("truncated",))


@cli_case
def case_truncated_parquet(d):
    p = write_log(d / "log.parquet", simulated_log())
    data = p.read_bytes()
    p.write_bytes(data[: len(data) // 2])
    return Case(p, ("truncated", "parquet"))


@cli_case
def case_truncated_bag(d):
    p = write_log(d / "bag", simulated_log())
    (db3,) = p.glob("*.db3")
    data = db3.read_bytes()
    db3.write_bytes(data[: len(data) // 2])
    return Case(p, ("truncated", "ros 2 bag"))


@cli_case
def case_wrong_dtype(d):
    p = good_csv(d / "log.csv")
    set_csv_cell(p, 6, "v", "abc")
    return Case(p, ("v row 6", "expected a number", "'abc'"))


@cli_case
def case_implausible_value(d):
    p = good_csv(d / "log.csv")
    set_csv_cell(p, 10, "psi", "1.6")  # 92°: lying on the ground
    return Case(p, ("psi row 10", "1.6", "plausible range", "1.5"))


@cli_case
def case_long_gap(d):
    log = simulated_log()
    keep = ~((log.t_state > 1.0) & (log.t_state < 1.0 + hw().max_gap + 0.55))  # states from 1.0 to 3.6 s
    sig = log_signals(log)
    sig.update({n: (t[keep], v[keep]) for n, (t, v) in sig.items() if n in STATES})
    p = write_table(d / "log.csv", sig)
    return Case(p, ("X:", "gap of 2.550 s", "after t = 1.000 s", "max_gap_s"))


@cli_case
def case_missing_topic(d):
    p = d / "bag"
    _bag_without_cmd_topic(p, simulated_log())
    return Case(p, ("missing topic", f"'{INPUT_TOPIC}'", "u_left"))


@cli_case
def case_file_not_found(d):
    return Case(d / "log.csv", ("not found",))


@cli_case
def case_unknown_extension(d):
    p = good_csv(d / "log.csv")
    p = p.rename(d / "log.txt")
    return Case(p, ("unknown log format",))


@cli_case
def case_corrupt_bag_metadata(d):
    p = write_log(d / "bag", simulated_log())
    text = (p / "metadata.yaml").read_text()
    (p / "metadata.yaml").write_text(text.replace("  files:", "  files: [", 1))  # an unclosed flow sequence
    return Case(p, ("metadata.yaml", "malformed yaml", "line"))


@cli_case
def case_heading_in_degrees_mid_way(d):
    p = good_csv(d / "log.csv")
    row = pl.int_range(pl.len())
    frame = pl.read_csv(p)
    frame.with_columns(pl.when(row >= 100).then(pl.col("theta") * (180 / np.pi)).otherwise(pl.col("theta"))
                       .alias("theta")).write_csv(p)
    return Case(p, ("theta row 100", "jumps from", "degrees"))


@cli_case
def case_stamped_in_milliseconds(d):
    log = simulated_log()
    p = write_log(d / "log.csv", Log(log.t_state * 1000, log.states, log.t_cmd * 1000, log.cmds))
    return Case(p, ("gap of 50.000 s", "max_gap_s", "median sample interval is 50 s", "check logs.time_scale"))


@cli_case
def case_time_scale_too_small(d):
    """A 50 s log read at time_scale 0.005: 0.25 s, a few transitions where the dataset needs 10."""
    p = write_log(d / "log.csv", simulated_log(n=1000))
    return Case(p, ("transition(s) at the 0.05 s period of dataset 'move_forward'", "fewer than the 10",
                    "n_clusters", "check logs.time_scale"), overrides=("system.logs.time_scale=0.005",))


BAD_CASES = list(CLI_CASES)


# the good runs through the CLI
@cli_case
def case_roundtrip_bag(d):
    return Case(write_log(d / "bag", simulated_log(np.pi - 0.3, 0.5, cmd_offset=0.0), wrap=True))


@dataclass
class Ran:
    case: Case
    root: Path
    before: dict
    result: MainResult | None = None

    @property
    def data(self) -> Path:
        return self.root / "data"

    @property
    def collected(self) -> Path:
        return self.data / "segway_hw" / "collect" / f"{DATASET}.parquet"

    def proc(self) -> MainResult:
        return self.result


def short_logs() -> list[str]:
    """Overrides letting every logs dataset take the ~100 transitions of these tests' logs (the
    config clusters into more; ingest refuses a log with fewer transitions than that)."""
    return [f"system.datasets.{d}.n_clusters=10" for d in hw().datasets]


def ingest_args(log: Path, root: Path, *extra: str) -> list[str]:
    return ["stage=ingest", "system=segway_hw", f"paths.data={root / 'data'}", f"paths.reports={root / 'reports'}",
            f'system.logs.files=["{log}"]', *short_logs(), *extra]


@pytest.fixture(scope="module")
def cli_runs(request, tmp_path_factory):
    """Build every CLI case the session selected and run each through the entry point, in this
    process (``python -m pipeline`` without a new interpreter; the real subprocess is
    tests/test_input_errors.py::test_through_the_real_cli)."""
    wanted = [name for name in CLI_CASES if any(
        item.module is request.module and getattr(item, "callspec", None) is not None
        and item.callspec.params.get("cli_case") == name for item in request.session.items)] or list(CLI_CASES)
    base = tmp_path_factory.mktemp("ingest_cli")
    runs = {}
    for name in wanted:
        root = base / name
        (root / "in").mkdir(parents=True)
        case = CLI_CASES[name](root / "in")
        runs[name] = Ran(case, root, snapshot(root / "in"))
        runs[name].result = run_main(*ingest_args(case.log, root, *case.overrides))
    return runs


# --- 1. bad inputs through the CLI ------------------------------------------------------------


@pytest.mark.parametrize("cli_case", BAD_CASES)
def test_bad_log_is_refused_with_one_error_line_and_no_artifact(cli_runs, cli_case):
    ran = cli_runs[cli_case]
    proc = ran.proc()
    log = ran.case.log
    lines = proc.stderr.splitlines()
    assert proc.code == 2, f"exit {proc.code}\nstdout:\n{proc.stdout}\nstderr:\n{proc.stderr}"
    assert len(lines) == 1, proc.stderr
    line = lines[0]
    assert line.startswith("error: "), line
    assert str(log) in line, line
    for word in ran.case.keywords:
        assert word.lower() in line.lower(), f"{word!r} not in {line!r}"
    # nothing written: no artifact, no temp file, not even a directory under paths.data
    assert not ran.collected.exists()
    assert not ran.data.exists() or not any(ran.data.rglob("*")), sorted(ran.data.rglob("*"))
    # the log (every file of a bag) byte-identical, and nothing added beside it
    assert snapshot(ran.root / "in") == ran.before


# --- bad inputs in process: the same reader, cases the CLI list leaves out --------------------
@pytest.mark.parametrize("name", ["log.csv", "log.parquet", "bag"])
def test_the_logs_the_bad_cases_break_ingest_when_whole(tmp_path, name):
    """The control: unedited, the bad cases' logs give all n transitions."""
    log = simulated_log()
    p = good_csv(tmp_path / name) if name == "log.csv" else write_log(tmp_path / name, log)
    x, u, x_next, segment, t0 = ingest(p)
    assert len(x) == log.n and t0 == 0.0  # commands 2 ms late, within command_latency_s
    np.testing.assert_array_equal(u, log.cmds)
    np.testing.assert_array_equal(segment, 0)
    if name == "log.csv":  # the extension is matched case-blind
        assert len(ingest(p.rename(tmp_path / "log.CSV"))[0]) == log.n


@pytest.mark.parametrize("text", [
    "nan", "Inf", "NaN", "-inf", "x1"])
def test_a_bad_cell_is_reported_at_its_own_row(tmp_path, text):
    p = good_csv(tmp_path / "log.csv")
    set_csv_cell(p, 8, "psi", text)
    with pytest.raises(LogError) as err:
        ingest(p)
    assert "psi row 8:" in str(err.value) and text.lower() in str(err.value).lower(), str(err.value)


def test_a_short_row_in_the_middle_is_refused(tmp_path):
    p = good_csv(tmp_path / "log.csv")
    lines = csv_lines(p)
    lines[41] = ",".join(lines[41].split(",")[:4]) + "\n"  # state row 40 lost its last 6 cells
    p.write_text("".join(lines))
    with pytest.raises(LogError, match="row 40"):
        ingest(p)


def test_a_signal_without_samples_says_so(tmp_path):
    p = good_csv(tmp_path / "log.csv")
    pl.read_csv(p).with_columns(pl.lit(None, dtype=pl.Float64).alias("psi")).write_csv(p)
    with pytest.raises(LogError, match=r"psi: no samples"):
        ingest(p)


def test_a_parquet_signal_without_samples_says_so(tmp_path):
    p = write_log(tmp_path / "log.parquet", simulated_log())
    pl.read_parquet(p).with_columns(pl.lit(None, dtype=pl.Float64).alias("psi")).write_parquet(p)
    with pytest.raises(LogError, match=r"psi: no samples"):
        ingest(p)


def test_error_messages_print_plain_numbers(tmp_path):
    p = good_csv(tmp_path / "log.csv")
    set_csv_cell(p, 10, "psi", "1.6")
    with pytest.raises(LogError) as err:
        ingest(p)
    assert "np.float64" not in str(err.value), str(err.value)


def test_a_missing_timestamp_is_reported_at_its_row(tmp_path):
    p = good_csv(tmp_path / "log.csv")
    set_csv_cell(p, 14, "t", "")
    with pytest.raises(LogError, match=r"log\.csv: t row 14: missing or NaN timestamp"):
        ingest(p)


def test_truncated_mcap_is_refused(tmp_path):
    p = write_log(tmp_path / "log.mcap", simulated_log())
    data = p.read_bytes()
    p.write_bytes(data[: len(data) // 2])
    with pytest.raises(LogError, match="truncated or malformed MCAP"):
        ingest(p)


@pytest.mark.parametrize(("jump", "refused"), [(0.9, False), (1.3, True)])
@pytest.mark.parametrize(("name", "where"), [("log.csv", "row 120"), ("bag", "message 60")])
def test_a_heading_jump_beyond_its_plausible_rate_is_refused(tmp_path, name, where, jump, refused):
    """Between samples 0.05 s apart θ may move 2 · 10 rad/s · 0.05 s + 0.1 rad = 1.1 rad (state 60
    is CSV row 120: states and commands alternate)."""
    assert heading_rate() == {"theta": 10.0}
    log = simulated_log()
    log.states[60:, TH] += jump
    p = write_log(tmp_path / name, log)
    if not refused:
        assert len(ingest(p)[0]) == log.n
        return
    with pytest.raises(LogError, match=rf"theta {where}: jumps from .* more than 1\.1 rad, from a plausible rate "
                                       r"of 10 rad/s \(units changed mid-log, degrees\?\)"):
        ingest(p)


def test_a_bag_without_its_metadata_is_not_a_bag(tmp_path):
    p = write_log(tmp_path / "bag", simulated_log())
    (p / "metadata.yaml").unlink()
    with pytest.raises(LogError, match="unknown log format"):
        ingest(p)


# --- 2. round trips ---------------------------------------------------------------------------
FORMATS = ["log.csv", "log.parquet", "log.mcap", "bag"]
HEADINGS = {"continuous": (0.2, 0.1), "wraps": (np.pi - 0.3, 0.5)}  # (θ0, yaw rate): 0.2→0.85, 2.84→5.49


def _assert_same_transitions(x, u, x_next, log: Log, count: int, atol=1e-12):
    np.testing.assert_allclose(x, log.states[:count], rtol=0, atol=atol)
    np.testing.assert_allclose(x_next, log.states[1:count + 1], rtol=0, atol=atol)
    np.testing.assert_array_equal(u, log.cmds[:count])


@pytest.mark.parametrize("heading", list(HEADINGS))
@pytest.mark.parametrize("name", FORMATS)
def test_round_trip_gives_back_the_simulated_transitions(tmp_path, name, heading):
    """Commands stamped with their states: states at the exact grid times come back to 1e-12, the
    commands held exactly, θ continuous though the log wraps it; n + 1 states and n commands
    give all n transitions (a command holds for one period past its stamp)."""
    wrap = heading == "wraps"
    log = simulated_log(*HEADINGS[heading], cmd_offset=0.0)
    if wrap:  # the log really does jump by 2π
        logged = log.logged_states(True)[:, TH]
        assert log.states[0, TH] < np.pi < log.states[-1, TH] and np.abs(np.diff(logged)).max() > 6.0
        assert np.abs(logged).max() <= np.pi
    assert np.abs(log.states[:, 5] - 0.138).max() < 0.05 and np.abs(log.states[:, 3]).max() < 0.3
    p = write_log(tmp_path / name, log, wrap=wrap)
    x, u, x_next, segment, t0 = ingest(p)
    assert t0 == 0.0
    assert len(x) == log.n
    np.testing.assert_array_equal(segment, 0)
    _assert_same_transitions(x, u, x_next, log, log.n)
    assert np.abs(x_next[:, TH] - x[:, TH]).max() < 0.1  # no 2π jump
    np.testing.assert_array_equal(x_next[:-1], x[1:])


@pytest.mark.parametrize("name", ["log.csv", "bag"])
def test_commands_stamped_after_their_states_are_held(tmp_path, name):
    """The twin's convention: u_k stamped t_k + 2 ms (< command_latency_s): every u_k comes back
    with its own interval."""
    log = simulated_log(cmd_offset=0.002)
    x, u, x_next, segment, t0 = ingest(write_log(tmp_path / name, log))
    assert len(x) == log.n
    np.testing.assert_array_equal(u, log.cmds)
    np.testing.assert_array_equal(segment, 0)
    np.testing.assert_allclose(x, log.states[:-1], rtol=0, atol=0.02)  # close; exact: below


def test_states_at_the_grid_times_come_back_exactly_when_commands_are_stamped_after_them(tmp_path):
    log = simulated_log(cmd_offset=0.002)
    x, u, x_next, segment, t0 = ingest(write_log(tmp_path / "log.csv", log))
    assert t0 == 0.0
    _assert_same_transitions(x, u, x_next, log, log.n)


@pytest.mark.parametrize("cli_case", ["roundtrip_bag"])
def test_ingest_stage_round_trips_a_bag(cli_runs, cli_case):
    ran = cli_runs[cli_case]
    proc = ran.proc()
    assert proc.code == 0, proc.stderr
    assert proc.stderr == ""
    assert f"{DATASET}: 100 transitions of 0.05 s in 1 segment(s)" in proc.stdout
    art = artifacts.read_artifact(ran.collected, artifacts.TRANSITIONS)
    log = simulated_log(*HEADINGS["wraps"], cmd_offset=0.0)
    x, u, x_next = (artifacts.to_numpy(art.frame, c) for c in ("x", "u", "x_next"))
    _assert_same_transitions(x, u, x_next, log, log.n)
    assert np.abs(x_next[:, TH] - x[:, TH]).max() < 0.1
    np.testing.assert_array_equal(art.frame["source_row"].to_numpy(), np.arange(log.n))
    assert art.meta["segments"] == 1 and art.meta["method"] == "logs" and art.meta["period"] == T
    assert art.meta["state_names"] == list(STATES) and art.meta["input_names"] == list(INPUTS)
    assert art.meta["angle_states"] == ["theta"]
    bag = ran.case.log
    assert art.provenance["inputs"] == {p.as_posix(): artifacts.sha256_file(p)
                                        for p in sorted(bag.rglob("*")) if p.is_file()}
    assert snapshot(ran.root / "in") == ran.before
    # one artifact per logs dataset, no temp file left
    assert sorted(p.name for p in ran.collected.parent.iterdir()) == sorted(f"{d}.parquet" for d in hw().datasets)


# --- 3. irregular rates -----------------------------------------------------------------------
OMEGA = 2 * np.pi * 0.7
PSI0 = 0.138
SMOOTH = {  # name: (f, max |f''|) of the pitch signals; the body signals are linear (interpolated exactly)
    "psi": (lambda t: PSI0 + 0.02 * np.sin(OMEGA * t), 0.02 * OMEGA**2),
    "psi_dot": (lambda t: 0.02 * OMEGA * np.cos(OMEGA * t), 0.02 * OMEGA**3),
}
LINEAR = {"X": lambda t: 0.2 * t, "Y": lambda t: 0.01 - 0.05 * t, "theta": lambda t: 0.3 * t,
          "v": lambda t: 0.2 + 0.0 * t, "theta_dot": lambda t: 0.3 + 0.0 * t}
T_CMD = 0.05 * np.arange(101)  # 20 Hz, 0 .. 5 s
CMD = {"u_left": 0.01 * np.arange(101) - 0.5, "u_right": 0.5 - 0.02 * np.arange(101)}
T0 = 0.013  # the body signals start last: the grid t_k = 0.013 + kT falls between c_k and c_{k+1}
GAP = (2.0, 2.5)


def _n_intervals(sig: dict, latency: float) -> int:
    """Grid intervals [t_k, t_{k+1}] (t_k = T0 + kT) with a state sample at or after t_{k+1} in every
    state signal and a command in force at t_k: the last one holds one period past its stamp."""
    last_state = min(sig[n][0][-1] for n in STATES)
    k = np.arange(1000)
    ok = (T0 + (k + 1) * T <= last_state + 1e-12) & (T0 + k * T + latency < T_CMD[-1] + T)
    return int(ok.sum())


def irregular_signals(rng, gap_in: str | None = None) -> dict:
    """Body (X, Y, θ, v, θ̇) at jittered 100 Hz, pitch (ψ, ψ̇) at jittered 50 Hz, commands at 20 Hz
    exactly: every signal at its own times, one CSV. ``gap_in`` cuts GAP out of one group."""
    t_body = T0 + 0.01 * np.arange(510) + rng.uniform(-0.003, 0.003, 510)
    t_body[0] = T0
    t_imu = 0.011 + 0.02 * np.arange(256) + rng.uniform(-0.006, 0.006, 256)
    t_imu[0] = 0.011
    times = {"body": t_body, "imu": t_imu, "cmd": T_CMD}
    if gap_in is not None:
        t = times[gap_in]
        times[gap_in] = t[(t <= GAP[0]) | (t >= GAP[1])]
    keep = {g: np.isin(t0, times[g]) for g, t0 in (("body", t_body), ("imu", t_imu), ("cmd", T_CMD))}
    out = {n: (times["body"], f(times["body"])) for n, f in LINEAR.items()}
    out.update({n: (times["imu"], f(times["imu"])) for n, (f, _) in SMOOTH.items()})
    out.update({n: (times["cmd"], v[keep["cmd"]]) for n, v in CMD.items()})
    return out


@pytest.mark.parametrize("latency,shift", [(0.0, 0), (0.03, 0), (0.037, 1), (0.045, 1)])
def test_irregular_rates_interpolate_states_and_hold_commands(tmp_path, latency, shift):
    """States: linear interpolation (exact for the linear signals, within the interpolation error
    (t − a)(b − t)/2 · max|f''| for the sinusoids). Inputs: the last command at or before
    t_k + latency; t_k + 0.037 = c_{k+1} exactly ("at or before" takes it)."""
    sig = irregular_signals(np.random.default_rng(1))
    p = write_table(tmp_path / "log.csv", sig)
    read = read_signals(p, hw().mapping, plausible=hw().plausible)
    for name, (t, v) in sig.items():  # each signal read back at its own rate, empty cells skipped
        np.testing.assert_array_equal(read[name].t, t)
        np.testing.assert_array_equal(read[name].values, v)
    x, u, x_next, segment, t0 = ingest(p, latency=latency)
    assert t0 == T0
    grid = T0 + T * np.arange(len(x) + 1)
    assert len(x) == _n_intervals(sig, latency)
    np.testing.assert_array_equal(segment, 0)
    xs = np.vstack([x, x_next[-1:]])
    np.testing.assert_array_equal(x_next[:-1], x[1:])
    for name, f in LINEAR.items():
        np.testing.assert_allclose(xs[:, STATES.index(name)], f(grid), rtol=0, atol=1e-12)
    t_imu = sig["psi"][0]
    i = np.searchsorted(t_imu, grid, side="right") - 1
    a, b = t_imu[i], t_imu[i + 1]
    for name, (f, curvature) in SMOOTH.items():
        err = np.abs(xs[:, STATES.index(name)] - f(grid))
        bound = (grid - a) * (b - grid) / 2 * curvature
        assert np.all(err <= bound * (1 + 1e-9) + 1e-15), (err - bound).max()
        assert err.max() > 0.1 * bound.max()  # really interpolated, not sampled at the grid
        np.testing.assert_allclose(xs[:, STATES.index(name)], np.interp(grid, t_imu, f(t_imu)), rtol=0, atol=1e-15)
    k = np.arange(len(x))
    inner = k + 1 < len(T_CMD)
    assert np.all((T_CMD[k[inner]] < grid[:-1][inner]) & (grid[:-1][inner] < T_CMD[k[inner] + 1]))
    for j, name in enumerate(INPUTS):  # past the last command, it is held
        np.testing.assert_array_equal(u[:, j], CMD[name][np.minimum(k + shift, len(T_CMD) - 1)])


@pytest.mark.parametrize("gap_in", ["body", "imu", "cmd"])
def test_a_gap_between_split_gap_and_max_gap_splits_the_log(tmp_path, gap_in):
    c = hw()
    sig = irregular_signals(np.random.default_rng(2), gap_in=gap_in)
    t_gap = sig[{"body": "X", "imu": "psi", "cmd": "u_left"}[gap_in]][0]
    g = int(np.argmax(np.diff(t_gap)))
    a, b = t_gap[g], t_gap[g + 1]
    assert c.split_gap < b - a < c.max_gap and a <= GAP[0] and b >= GAP[1]
    x, u, x_next, segment, t0 = ingest(write_table(tmp_path / "log.csv", sig))
    t_k = x[:, 0] / 0.2  # X = 0.2 t: each transition's grid time
    np.testing.assert_allclose(x_next[:, 0] / 0.2 - t_k, T, rtol=0, atol=1e-9)
    assert np.all((t_k + T <= a + 1e-9) | (t_k >= b - 1e-9))  # no transition spans the gap
    full = dict(irregular_signals(np.random.default_rng(2)))  # the same log without the gap
    grid = t0 + T * np.arange(_n_intervals(full, c.latency) + 1)
    expected = (grid[1:] <= a) | (grid[:-1] >= b)  # every interval that does not
    np.testing.assert_allclose(t_k, grid[:-1][expected], rtol=0, atol=1e-9)
    before = t_k < a
    assert 0 < before.sum() < len(t_k)
    assert len(set(segment[before])) == 1 and len(set(segment[~before])) == 1  # two segments
    assert segment[0] == 0 and segment[-1] > 0 and np.all(np.diff(segment) >= 0)
    same = segment[1:] == segment[:-1]
    np.testing.assert_array_equal(x_next[:-1][same], x[1:][same])
    np.testing.assert_array_equal(u[:, 0], CMD["u_left"][np.searchsorted(T_CMD, t_k + c.latency + 1e-12) - 1])




def test_segments_are_numbered_consecutively(tmp_path):
    x, u, x_next, segment, t0 = ingest(write_table(tmp_path / "log.csv",
                                                   irregular_signals(np.random.default_rng(2), gap_in="body")))
    assert set(segment) == {0, 1}


def test_ingest_stage_counts_the_segments(tmp_path, caplog):
    caplog.set_level(logging.INFO)
    log = write_table(tmp_path / "log.csv", irregular_signals(np.random.default_rng(3), gap_in="body"))
    art = run_ingest_stage(log, tmp_path)
    x, u, x_next, segment, _ = ingest(log)
    np.testing.assert_array_equal(artifacts.to_numpy(art.frame, "x"), x)
    np.testing.assert_array_equal(artifacts.to_numpy(art.frame, "u"), u)
    np.testing.assert_array_equal(artifacts.to_numpy(art.frame, "x_next"), x_next)
    assert f"{len(x)} transitions of 0.05 s in 2 segment(s)" in caplog.text
    assert art.meta["segments"] == 2


# --- 4. the committed twin logs ---------------------------------------------------------------
def run_ingest_stage(log: Path, root: Path, *extra: str):
    """stages/ingest.py in process on ``log`` (paths.data = root/data_<log name>); its artifact."""
    from stages import ingest as ingest_stage

    data = root / f"data_{log.name}"
    with compose_config(["stage=ingest", "system=segway_hw", f"paths.data={data}", f"paths.reports={root / 'reports'}",
                         f'system.logs.files=["{log}"]', *short_logs(), *extra]) as cfg:
        ingest_stage.run(cfg)
    return artifacts.read_artifact(data / "segway_hw" / "collect" / f"{DATASET}.parquet", artifacts.TRANSITIONS)


@pytest.fixture(scope="module")
def twin_ingested(tmp_path_factory):
    """The stage (in process) on copies of data/segway_hw/logs/twin.csv and twin_bag."""
    root = tmp_path_factory.mktemp("twin")
    shutil.copy2(TWIN_LOGS / "twin.csv", root / "twin.csv")
    shutil.copy2(TWIN_LOGS / "twin.meta.json", root / "twin.meta.json")
    shutil.copytree(TWIN_LOGS / "twin_bag", root / "twin_bag")
    before = snapshot(root)
    out = {name: run_ingest_stage(root / name, root) for name in ("twin.csv", "twin_bag")}
    after = snapshot(root)
    return root, out, before, after


def test_twin_csv_and_bag_ingest_to_the_same_transitions(twin_ingested):
    root, out, before, after = twin_ingested
    csv, bag = out["twin.csv"], out["twin_bag"]
    for art in (csv, bag):
        assert art.frame.height == 1200  # 60 s at 20 Hz: 1201 states, 1200 commands
        assert art.meta["segments"] == 1 and art.meta["period"] == T
    for col in ("x", "u", "x_next"):
        np.testing.assert_allclose(artifacts.to_numpy(csv.frame, col), artifacts.to_numpy(bag.frame, col),
                                   rtol=0, atol=1e-12)
    x, xn = artifacts.to_numpy(bag.frame, "x"), artifacts.to_numpy(bag.frame, "x_next")
    assert np.abs(xn[:, TH] - x[:, TH]).max() < 0.2  # θ continuous
    np.testing.assert_array_equal(xn[:-1], x[1:])
    # the logs are only read
    assert {k: v for k, v in after.items() if not k.startswith("data_")} == before


def test_twin_csv_and_bag_hold_the_same_samples():
    c = hw()
    csv = read_signals(TWIN_LOGS / "twin.csv", c.mapping, plausible=c.plausible)
    bag = read_signals(TWIN_LOGS / "twin_bag", c.mapping, plausible=c.plausible)
    for name in STATES + INPUTS:
        np.testing.assert_allclose(csv[name].t, bag[name].t, rtol=0, atol=1e-9)  # bag: integer ns
        np.testing.assert_array_equal(csv[name].values, bag[name].values)
    assert len(csv["X"].t) == 1201 and len(csv["u_left"].t) == 1200
    np.testing.assert_allclose(csv["u_left"].t - csv["X"].t[:-1], 0.002, rtol=0, atol=1e-9)


def test_twin_logs_say_they_come_from_a_simulated_twin():
    bag_meta = json.loads((TWIN_LOGS / "twin_bag" / "diffgp.json").read_text())
    csv_meta = json.loads((TWIN_LOGS / "twin.meta.json").read_text())
    assert bag_meta == csv_meta
    assert "simulated twin" in bag_meta["source"] and "not a real robot" in bag_meta["source"]
    assert bag_meta["system"] == "segway_hw"
    assert bag_meta["state_names"].split(",") == list(STATES)
    assert bag_meta["input_names"].split(",") == list(INPUTS)
    assert float(bag_meta["rate_hz"]) == pytest.approx(1 / T)
    assert math.isclose(json.loads(bag_meta["twin"])["command_latency_s"], 0.002)


# --- 5. commands averaged or held -------------------------------------------------------------
H = 0.01  # s: the 100 Hz command period of these logs, T = 5 H


def fast_command_signals(cmd: Callable[[np.ndarray], np.ndarray], duration: float = 5.0) -> dict:
    """The LINEAR / SMOOTH states at 100 Hz over [0, duration] and both inputs commanded
    ``cmd(t_j)`` at t_j = j H, 0.1 s past the states (so the last one never holds in the tests' windows)."""
    t = H * np.arange(int(round(duration / H)) + 1)
    t_cmd = H * np.arange(int(round((duration + 0.1) / H)) + 1)
    out = {n: (t, f(t)) for n, f in LINEAR.items()}
    out.update({n: (t, f(t)) for n, (f, _) in SMOOTH.items()})
    out.update({n: (t_cmd, sign * cmd(t_cmd)) for n, sign in zip(INPUTS, (1.0, -1.0))})
    return out


def test_command_modes_are_the_configs():
    from pipeline import config as schema
    from pipeline.logs.resample import COMMAND_MODES

    assert set(schema.CommandMode) == set(COMMAND_MODES)
    assert schema.LogsConfig().commands == schema.CommandMode.average == "average"
    with pytest.raises(ValueError, match="commands = 'held'"):
        resample_transitions({}, (), (), T, 0.2, 2.0, commands="held")
    with pytest.raises(Exception, match="system.logs.commands=averge"):  # a typo fails composition
        with compose_config(["stage=ingest", "system=segway_hw", "system.logs.commands=averge"]):
            pass


@pytest.mark.parametrize("latency", [0.0, 0.004, 0.013, 0.02, 0.037])
def test_averaged_commands_are_the_mean_of_a_100_hz_ramp_shifted_by_the_latency(tmp_path, latency):
    """Commands u(t_j) = t_j at 100 Hz, each held for H: the piecewise-constant ramp is t − (t mod H),
    and (t mod H) averages H/2 over any window of 5 H, so u_k = t_k + L + 2H for every latency L
    (the window [t_k + L, t_{k+1} + L) cuts commands at any phase). Holding takes the command of
    t_k + L alone: H ⌊(t_k + L)/H⌋."""
    p = write_table(tmp_path / "log.csv", fast_command_signals(lambda t: t))
    x, u, x_next, segment, t0 = ingest(p, latency=latency)
    assert t0 == 0.0 and len(x) == 100
    grid = T * np.arange(len(x))
    np.testing.assert_allclose(u[:, 0], grid + latency + 2 * H, rtol=0, atol=1e-12)
    np.testing.assert_allclose(u[:, 1], -(grid + latency + 2 * H), rtol=0, atol=1e-12)
    np.testing.assert_allclose(x[:, STATES.index("X")], LINEAR["X"](grid), rtol=0, atol=1e-12)  # states as before
    held = ingest(p, latency=latency, commands="hold")
    np.testing.assert_allclose(held[1][:, 0], H * np.floor((grid + latency) / H + 1e-6), rtol=0, atol=1e-12)
    for a, b in zip((x, x_next, segment, t0), (held[0], held[2], held[3], held[4])):
        np.testing.assert_array_equal(a, b)  # only the inputs differ


def test_averaged_commands_of_a_100_hz_square_wave(tmp_path):
    """±1 alternating every H: five commands per interval, starting +1 on even intervals: ±1/5.
    The window boundaries 0.05 k and stamps 0.01 j agree to rounding only (0.05 · 3 ≠ 0.01 · 15)."""
    p = write_table(tmp_path / "log.csv", fast_command_signals(lambda t: np.where(np.round(t / H) % 2, -1.0, 1.0)))
    x, u, *_ = ingest(p, latency=0.0)
    k = np.arange(len(x))
    np.testing.assert_allclose(u[:, 0], np.where(k % 2, -0.2, 0.2), rtol=0, atol=1e-12)
    np.testing.assert_array_equal(ingest(p, latency=0.0, commands="hold")[1][:, 0], np.where(k % 2, -1.0, 1.0))


@pytest.mark.parametrize(("cmd_offset", "latency"), [(0.0, None), (0.002, None), (0.002, 0.03), (0.0, 0.0)])
def test_averaging_is_holding_at_the_control_rate(tmp_path, cmd_offset, latency):
    """20 Hz commands at a 0.05 s period: one command per interval, held in either mode bit for bit,
    the stamp inside the window (0.002 + 0.05 within [0.03, 0.08)) or on its boundary."""
    p = write_log(tmp_path / "log.csv", simulated_log(cmd_offset=cmd_offset))
    for a, b in zip(ingest(p, latency, "average"), ingest(p, latency, "hold")):
        np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize("latency", [0.0, 0.03, 0.037, 0.045])
def test_averaging_is_holding_for_the_irregular_20_hz_commands(tmp_path, latency):
    p = write_table(tmp_path / "log.csv", irregular_signals(np.random.default_rng(1)))
    for a, b in zip(ingest(p, latency, "average"), ingest(p, latency, "hold")):
        np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize("name", ["twin.csv", "twin_bag"])
def test_the_twin_logs_give_the_same_transitions_averaged_or_held(name):
    """The committed 20 Hz twin logs (commands stamped 2 ms after their states, command_latency_s
    0.01): bit for bit the transitions of ``hold``. Averaged over [t_k + 0.01, t_{k+1} + 0.01), each
    u_k would be 0.84 u_k + 0.16 u_{k+1}; the 20 Hz commands are held instead."""
    from pipeline.logs.resample import averages

    sig = read_signals(TWIN_LOGS / name, hw().mapping, plausible=hw().plausible, angles=heading_rate())
    assert not any(averages(sig[n], T, "average") for n in INPUTS)
    c = hw()
    run = functools.partial(resample_transitions, sig, STATES, INPUTS, c.period, c.split_gap, c.max_gap, ("theta",),
                            command_latency=c.latency)
    for a, b in zip(run(commands="average"), run(commands="hold")):
        np.testing.assert_array_equal(a, b)


def _log_with_100_hz_commands(path: Path) -> tuple[Path, Log]:
    """simulated_log()'s 20 Hz states; each u_k sent 5 times (u_k + 0.1 (m − 2), m = 0..4) at
    t_k + 0.002 + m H."""
    log = simulated_log()
    t_cmd = (log.t_cmd[:, None] + H * np.arange(5)).ravel()
    cmds = (log.cmds[:, None, :] + 0.1 * (np.arange(5) - 2)[None, :, None]).reshape(-1, len(INPUTS))
    sig = log_signals(log)
    sig.update({n: (t_cmd, cmds[:, i]) for i, n in enumerate(INPUTS)})
    return write_table(path, sig), log


@pytest.mark.parametrize("mode", ["average", "hold"])
def test_ingest_stage_reports_the_rates_and_the_command_mode(tmp_path, caplog, mode):
    caplog.set_level(logging.INFO)
    p, log = _log_with_100_hz_commands(tmp_path / "log.csv")
    art = run_ingest_stage(p, tmp_path, f"system.logs.commands={mode}")
    out = caplog.text
    x, u, x_next, segment, _ = ingest(p, commands=mode)
    np.testing.assert_array_equal(artifacts.to_numpy(art.frame, "u"), u)
    np.testing.assert_array_equal(artifacts.to_numpy(art.frame, "x"), x)
    assert art.meta["commands"] == mode
    assert art.meta["commands_per_interval"] == pytest.approx(5.0)
    assert art.meta["averaged_inputs"] == (list(INPUTS) if mode == "average" else [])
    rates = art.meta["rates"]
    assert set(rates) == set(STATES + INPUTS)
    assert rates["X"]["samples"] == log.n + 1 and rates["X"]["hz"] == pytest.approx(20.0)
    assert rates["u_left"]["samples"] == 5 * log.n and rates["u_left"]["hz"] == pytest.approx(100.0)
    assert "ingest: median sample rates: X 20 Hz (101 samples), " in out
    assert "u_left 100 Hz (500 samples), u_right 100 Hz (500 samples)" in out
    summary = {"average": "commands averaged over each 0.05 s interval (median 5.0 commands per interval)",
               "hold": "commands held (median 5.0 commands per interval)"}[mode]
    assert f"{DATASET}: {len(x)} transitions of 0.05 s in 1 segment(s) from 1 log(s), {summary} -> " in out
    assert "warning" not in out


def test_the_twin_logs_say_their_commands_are_held(twin_ingested):
    _, out, _, _ = twin_ingested
    for art in out.values():
        assert art.meta["commands"] == "average" and art.meta["averaged_inputs"] == []
        assert art.meta["commands_per_interval"] == pytest.approx(1.0)
        assert art.meta["rates"]["u_left"] == {"hz": pytest.approx(20.0), "samples": 1200}


@pytest.mark.parametrize(("time_scale", "warned"), [("1.0", True), ("0.001", False)])
def test_a_log_stamped_in_milliseconds_warns_to_check_the_time_scale(tmp_path, caplog, time_scale, warned):
    caplog.set_level(logging.INFO)
    log = simulated_log()
    p = write_log(tmp_path / "log.csv", Log(log.t_state * 1000, log.states, log.t_cmd * 1000, log.cmds))
    overrides = (f"system.logs.time_scale={time_scale}",)
    if warned:  # then the 50 s steps exceed max_gap_s: the error says it too
        with pytest.raises(LogError, match="check logs.time_scale"):
            run_ingest_stage(p, tmp_path, *overrides)
    else:
        assert run_ingest_stage(p, tmp_path, *overrides).frame.height == log.n
    out = "\n".join(r.getMessage() for r in caplog.records)
    lines = [line for line in out.splitlines() if "warning" in line]
    if not warned:
        assert lines == []
        return
    assert len(lines) == len(STATES + INPUTS)  # one per signal
    assert lines[0] == (f"ingest: warning: {p}: X: the median sample interval is 50 s (0.02 Hz): check "
                        "logs.time_scale (times x time_scale must be seconds: 0.001 for a log stamped in milliseconds)")


@pytest.mark.parametrize(("dt", "warned"), [(2.0, True), (1.0, False), (1e-3, False), (2e-5, False), (5e-6, True)])
def test_rate_warnings_flag_a_rate_below_1_hz_or_above_100_khz(dt, warned):
    from pipeline.logs.resample import rate_warnings
    from pipeline.logs.signals import Signal

    sig = {"a": Signal(t=dt * np.arange(10), values=np.zeros(10)), "b": Signal(t=np.array([0.0]), values=np.zeros(1))}
    lines = rate_warnings(sig, "log.csv")
    assert len(lines) == int(warned)
    if warned:
        assert lines[0].startswith("log.csv: a: the median sample interval is") and "check logs.time_scale" in lines[0]


def test_averaged_commands_give_the_exact_model_of_a_100_hz_log_a_far_lower_error_floor(tmp_path):
    """The pendulum of conf/system/pendulum.yaml near hanging, driven by a torque changing every
    H = 0.01 s (U(−0.5, 0.5) N·m), states and commands logged at 100 Hz; at T = 0.05 s the RK4 map
    of the exact model from (x_k, u_k) against x_{k+1}, RMS per state / std(Δx). Held, u_k is the
    first of five torques: θ̇ is off by about its whole change (1.4). Averaged, θ̇ is exact to
    0.005 (the model is affine in u); θ keeps 0.05, the within-interval ∫(T − s) u(s) ds that no
    constant input reproduces. Measured: 0.055 / 0.0046 against 0.18 / 1.40."""
    from conftest import pendulum

    model = pendulum()
    rng = np.random.default_rng(0)
    torques = rng.uniform(-0.5, 0.5, 500)
    xs = [np.array([np.pi, 0.0])]
    for tau in torques:
        xs.append(model.step_numpy(xs[-1][None], np.array([[tau]]), H, 10)[0])
    xs = np.array(xs)
    t = H * np.arange(len(xs))
    p = write_table(tmp_path / "pendulum.csv", {"theta": (t, xs[:, 0]), "theta_dot": (t, xs[:, 1]),
                                                 "u": (t[:-1], torques)})
    names = model.state_names + model.input_names
    signals = read_signals(p, {n: SignalSource(column=n) for n in names})
    err = {}
    for mode in ("average", "hold"):
        x, u, x_next, segment, t0 = resample_transitions(signals, model.state_names, model.input_names, T, 0.2, 2.0,
                                                         model.angle_states, commands=mode)
        assert len(x) == 100 and t0 == 0.0
        pred = model.step_numpy(x, u, T, 50)
        err[mode] = np.sqrt(np.mean((pred - x_next) ** 2, axis=0)) / np.std(x_next - x, axis=0)
    np.testing.assert_array_less(err["average"], [0.1, 0.01])
    np.testing.assert_array_less([0.1, 1.0], err["hold"])
    assert err["hold"][1] / err["average"][1] > 100  # θ̇: measured 305
    assert err["hold"].max() / err["average"].max() > 10  # the worse state: measured 26
