"""A corpus of malformed inputs through the entry point: every case keeps the four promises of the
README's "Promises" section.

Each case builds its input (a log, a bag folder, config overrides, or an artifact under
``paths.data``) in a temporary folder and runs ``pipeline.cli.main`` in this process
(conftest.run_main). Then:

1. stderr is exactly one line, ``error: <where>: <problem>`` (``where`` named in the line);
2. the exit status is 2;
3. nothing is written: the temporary folder (inputs, ``paths.data``, ``paths.reports``) holds the
   same entries afterwards, no artifact, no temporary, no new folder;
4. the input is untouched: every file's bytes and mtime are the same.

Groups: CSV / Parquet / MCAP logs and ROS 2 bag folders (``stage=ingest system=segway_hw``),
config overrides (``stage=collect system=pendulum`` and ``system=segway_hw``), artifacts
(``stage=cluster`` / ``stage=fit system=pendulum``, from one tiny collect).
"""

from __future__ import annotations

import hashlib
import json
import shutil
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import polars as pl
import pyarrow.parquet as pq
import pytest

from conftest import assert_one_error_line, csv_lines, run_main, set_csv_cell

from pipeline import artifacts
from pipeline.logs.writers import write_csv, write_rosbag2

STATES = ("X", "Y", "theta", "v", "theta_dot", "psi", "psi_dot")
INPUTS = ("u_left", "u_right")
T = 0.05
N_STATES = 201  # 10 s at 20 Hz: ~200 transitions (the runs cluster into 10)


@dataclass
class Case:
    args: list[str]  # the CLI arguments (paths filled in)
    where: str  # must appear in the error line
    keywords: tuple[str, ...] = ()  # (case-insensitive) also in the error line


CASES: dict[str, Callable[[Path], Case]] = {}


def case(fn):
    """Marks a builder; every module-level ``case_<name>`` is registered as <name> (below)."""
    return fn


def state(root: Path) -> dict[str, tuple[str | None, int]]:
    """Every entry under ``root``: (sha256 of a file or None for a folder, mtime in ns)."""
    return {p.relative_to(root).as_posix(): (hashlib.sha256(p.read_bytes()).hexdigest() if p.is_file() else None,
                                             p.stat().st_mtime_ns if p.is_file() else 0)
            for p in sorted(root.rglob("*"))}


# --- logs --------------------------------------------------------------------------------------
def _signals(n: int = N_STATES, time_scale: float = 1.0):
    """A smooth, plausible segway log: states at kT, commands 2 ms later."""
    k = np.arange(n)
    t = k * T
    states = np.column_stack([0.01 * k, 0.002 * k, 0.2 + 0.004 * k, 0.1 + 0.05 * np.sin(0.1 * k),
                              0.08 + 0.02 * np.cos(0.1 * k), 0.138 + 0.02 * np.sin(0.3 * k),
                              0.1 * np.cos(0.3 * k)])
    cmds = np.column_stack([0.5 * np.sin(0.2 * k[:-1]), 0.5 * np.cos(0.2 * k[:-1])])
    return t * time_scale, states, (t[:-1] + 0.002) * time_scale, cmds


def _table(n: int = N_STATES, time_scale: float = 1.0) -> pl.DataFrame:
    t_s, states, t_c, cmds = _signals(n, time_scale)
    t = np.concatenate([t_s, t_c])
    cols = {}
    for i, name in enumerate(STATES):
        cols[name] = np.concatenate([states[:, i], np.full(len(t_c), np.nan)])
    for i, name in enumerate(INPUTS):
        cols[name] = np.concatenate([np.full(len(t_s), np.nan), cmds[:, i]])
    order = np.argsort(t, kind="stable")
    return pl.DataFrame({"t": t[order], **{c: v[order] for c, v in cols.items()}}).fill_nan(None)


def good_csv(d: Path, name: str = "log.csv", **kw) -> Path:
    frame = _table(**kw)
    path = d / name
    write_csv(path, frame["t"].to_numpy(), {c: frame[c].to_numpy() for c in frame.columns if c != "t"})
    return path


def good_bag(d: Path, name: str = "bag") -> Path:
    path = d / name
    write_rosbag2(path, *_signals())
    return path


def ingest(d: Path, log: Path | str, *extra: str) -> list[str]:
    return ["stage=ingest", "system=segway_hw", f"paths.data={d}/data", f"paths.reports={d}/reports",
            f'system.logs.files=["{log}"]', "system.datasets.move_forward.n_clusters=10",
            "system.datasets.robustness.n_clusters=10", *extra]


def csv_case(edit, *keywords, extra=()):
    """A case from the good CSV edited by ``edit(path)``."""
    def build(d: Path) -> Case:
        p = good_csv(d / "in")
        edit(p)
        return Case(ingest(d, p, *extra), str(p), keywords)
    return build


def _cell(row, column, text):
    return lambda p: set_csv_cell(p, row, column, text)


def _drop(column):
    return lambda p: pl.read_csv(p).drop(column).write_csv(p)


def _rewrite(fn):
    return lambda p: p.write_text(fn(p.read_text()))


def _bytes(fn):
    return lambda p: p.write_bytes(fn(p.read_bytes()))


case_csv_missing_state_column = case(csv_case(_drop("psi_dot"), "missing column", "psi_dot"))
case_csv_missing_input_column = case(csv_case(_drop("u_right"), "missing column", "u_right"))
case_csv_missing_time_column = case(csv_case(_drop("t"), "missing column", "'t'"))
case_csv_nan = case(csv_case(_cell(8, "psi", "NaN"), "psi row 8", "not finite"))
case_csv_nan_lowercase = case(csv_case(_cell(8, "v", "nan"), "v row 8", "not finite"))
case_csv_inf = case(csv_case(_cell(12, "psi_dot", "inf"), "psi_dot row 12", "not finite"))
case_csv_minus_inf_command = case(csv_case(_cell(13, "u_left", "-inf"), "u_left row 13", "not finite"))
case_csv_overflowing_number = case(csv_case(_cell(10, "X", "1e400"), "X row 10", "not finite"))
case_csv_text_in_numeric_column = case(csv_case(_cell(6, "v", "abc"), "v row 6", "expected a number"))
case_csv_text_in_time_column = case(csv_case(_cell(6, "t", "noon"), "t row 6", "expected a number"))
case_csv_missing_timestamp = case(csv_case(_cell(14, "t", ""), "t row 14", "timestamp"))
case_csv_nan_timestamp = case(csv_case(_cell(14, "t", "nan"), "row 14", "timestamp"))
case_csv_duplicate_timestamp = case(csv_case(
    _rewrite(lambda s: "".join(s.splitlines(keepends=True)[:22] + s.splitlines(keepends=True)[21:])),
    "duplicate timestamp"))
case_csv_time_goes_back = case(csv_case(_cell(20, "t", "0.43"), "row 20", "goes back"))
case_csv_value_outside_plausible = case(csv_case(_cell(10, "psi", "1.6"), "psi row 10", "plausible range"))
case_csv_command_outside_plausible = case(csv_case(_cell(11, "u_right", "60"), "u_right row 11", "plausible"))


@case
def case_csv_empty_file(d):
    p = d / "in" / "log.csv"
    p.parent.mkdir(parents=True, exist_ok=True)
    p.write_bytes(b"")
    return Case(ingest(d, p), str(p), ("empty file",))


case_csv_header_only = case(csv_case(_rewrite(lambda s: s.splitlines(keepends=True)[0]), "no rows"))
case_csv_header_without_newline = case(csv_case(_rewrite(lambda s: s.splitlines()[0]), "no rows"))
case_csv_truncated_last_line = case(csv_case(_rewrite(lambda s: s[: s.rstrip("\n").rindex(",") - 3]), "truncated"))
case_csv_short_row_in_the_middle = case(csv_case(
    _rewrite(lambda s: "".join(ln if k != 41 else ",".join(ln.split(",")[:4]) + "\n"
                               for k, ln in enumerate(s.splitlines(keepends=True)))), "row 40"))
case_csv_extra_field_in_a_row = case(csv_case(
    _rewrite(lambda s: "".join(ln if k != 30 else ln.rstrip("\n") + ",1.0\n"
                               for k, ln in enumerate(s.splitlines(keepends=True)))), "row 29 (line 31)"))
case_csv_semicolon_delimiter = case(csv_case(_rewrite(lambda s: s.replace(",", ";")), "missing column"))
case_csv_tab_delimiter = case(csv_case(_rewrite(lambda s: s.replace(",", "\t")), "missing column"))
case_csv_binary_garbage = case(csv_case(_bytes(lambda b: bytes(range(256)) * 40)))
case_csv_garbage_after_header = case(csv_case(_bytes(lambda b: b.split(b"\n", 1)[0] + b"\n" + bytes(range(256)) * 4)))
case_csv_latin1_cell = case(csv_case(_bytes(lambda b: b.replace(b"\n", b"\n\xe9\xe8,", 1))))
case_csv_bom_and_missing_column = case(csv_case(
    _bytes(lambda b: b"\xef\xbb\xbf" + b.replace(b",psi_dot", b",psi_dt", 1)), "missing column", "psi_dot"))
case_csv_duplicated_header_name = case(csv_case(_rewrite(lambda s: s.replace(",Y,", ",X,", 1))))
case_csv_heading_in_degrees_mid_way = case(csv_case(
    lambda p: pl.read_csv(p).with_columns(
        pl.when(pl.int_range(pl.len()) >= 100).then(pl.col("theta") * (180 / np.pi)).otherwise(pl.col("theta"))
        .alias("theta")).write_csv(p), "theta row 100", "jumps"))
case_csv_all_empty_column = case(csv_case(
    lambda p: pl.read_csv(p).with_columns(pl.lit(None, dtype=pl.Float64).alias("psi")).write_csv(p), "psi: no samples"))
case_csv_constant_time = case(csv_case(
    lambda p: pl.read_csv(p).with_columns(pl.lit(1.0).alias("t")).write_csv(p), "duplicate timestamp"))


@case
def case_csv_gap_over_max_gap(d):
    frame = _table()
    frame = frame.filter(~((pl.col("t") > 2.0) & (pl.col("t") < 4.6)))
    p = d / "in" / "log.csv"
    p.parent.mkdir(parents=True)
    write_csv(p, frame["t"].to_numpy(), {c: frame[c].to_numpy() for c in frame.columns if c != "t"})
    return Case(ingest(d, p), str(p), ("gap of", "max_gap_s"))


@case
def case_csv_stamped_in_ms_without_time_scale(d):
    p = good_csv(d / "in", time_scale=1000.0)
    return Case(ingest(d, p), str(p), ("max_gap_s", "check logs.time_scale"))


@case
def case_csv_too_few_transitions(d):
    p = good_csv(d / "in", n=6)
    return Case(ingest(d, p), str(p), ("fewer than",))


@case
def case_csv_single_row(d):
    p = good_csv(d / "in", n=1)
    return Case(ingest(d, p), str(p), ())


@case
def case_csv_time_scale_too_small(d):
    p = good_csv(d / "in")
    return Case(ingest(d, p, "system.logs.time_scale=0.001"), str(p), ("less than one period", "time_scale"))


@case
def case_csv_second_dataset_needs_more(d):
    """The first logs dataset would be written; the second needs more transitions than the log has."""
    p = good_csv(d / "in")
    return Case(ingest(d, p, "system.datasets.robustness.n_clusters=300", "system.datasets.robustness.n=300"),
                str(p), ("fewer than", "robustness"))


@case
def case_log_not_found(d):
    (d / "in").mkdir()
    p = d / "in" / "nosuch.csv"
    return Case(ingest(d, p), str(p), ("not found",))


@case
def case_log_unknown_extension(d):
    p = good_csv(d / "in")
    q = p.rename(p.with_suffix(".txt"))
    return Case(ingest(d, q), str(q), ("unknown log format",))


@case
def case_log_plain_folder(d):
    p = d / "in" / "folder"
    p.mkdir(parents=True)
    (p / "log.csv").write_text("t,X\n0,1\n")
    return Case(ingest(d, p), str(p), ("unknown log format",))


@case
def case_log_csv_is_a_folder(d):
    p = d / "in" / "log.csv"
    p.mkdir(parents=True)
    return Case(ingest(d, p), str(p), ())


@case
def case_parquet_truncated(d):
    p = d / "in" / "log.parquet"
    p.parent.mkdir(parents=True)
    _table().write_parquet(p)
    p.write_bytes(p.read_bytes()[: p.stat().st_size // 2])
    return Case(ingest(d, p), str(p), ("parquet",))


@case
def case_parquet_missing_column(d):
    p = d / "in" / "log.parquet"
    p.parent.mkdir(parents=True)
    _table().drop("psi").write_parquet(p)
    return Case(ingest(d, p), str(p), ("missing column", "psi"))


@case
def case_parquet_text_column(d):
    p = d / "in" / "log.parquet"
    p.parent.mkdir(parents=True)
    frame = _table()
    frame.with_columns(pl.col("v").cast(pl.String).fill_null("").str.replace(r"^$", "x").alias("v")).write_parquet(p)
    return Case(ingest(d, p), str(p), ("expected a number",))


@case
def case_parquet_nan_value(d):
    p = d / "in" / "log.parquet"
    p.parent.mkdir(parents=True)
    frame = _table()
    psi = frame["psi"].to_numpy().copy()
    psi[20] = np.nan  # a real NaN (not a null: polars writes nulls for missing samples)
    frame.with_columns(pl.Series("psi", psi, nan_to_null=False)).write_parquet(p)
    return Case(ingest(d, p), str(p), ("not finite",))


@case
def case_mcap_garbage(d):
    p = d / "in" / "log.mcap"
    p.parent.mkdir(parents=True)
    p.write_bytes(b"\x89MCAP0\r\n" + bytes(range(256)) * 8)
    return Case(ingest(d, p), str(p), ("mcap",))


# --- ROS 2 bag folders -------------------------------------------------------------------------
def bag_case(edit, *keywords, where="bag", extra=()):
    def build(d: Path) -> Case:
        p = good_bag(d / "in")
        edit(p)
        return Case(ingest(d, p, *extra), str(p / where) if where != "bag" else str(p), keywords)
    return build


def _meta(fn):
    return lambda p: (p / "metadata.yaml").write_bytes(fn((p / "metadata.yaml").read_bytes()))


def _meta_replace(old: str, new: str):
    def edit(p):
        text = (p / "metadata.yaml").read_text()
        assert old in text, old
        (p / "metadata.yaml").write_text(text.replace(old, new, 1))
    return edit


def _db3(fn):
    def edit(p):
        (db3,) = p.glob("*.db3")
        fn(db3)
    return edit


case_bag_metadata_missing = case(bag_case(lambda p: (p / "metadata.yaml").unlink(), "unknown log format"))
case_bag_metadata_empty = case(bag_case(_meta(lambda b: b""), "rosbag2_bagfile_information", where="metadata.yaml"))
case_bag_metadata_unclosed_flow = case(bag_case(_meta_replace("  files:", "  files: ["), "malformed yaml",
                                                where="metadata.yaml"))
case_bag_metadata_bad_indent = case(bag_case(_meta_replace("  version: 8", "    version: 8\n bad: [1"),
                                             "malformed yaml", where="metadata.yaml"))
case_bag_metadata_binary = case(bag_case(_meta(lambda b: b"\xff\xfe\x00" + bytes(range(256))), "utf-8",
                                         where="metadata.yaml"))
case_bag_metadata_a_list = case(bag_case(_meta(lambda b: b"- 1\n- 2\n"), "rosbag2_bagfile_information",
                                         where="metadata.yaml"))
case_bag_metadata_a_scalar = case(bag_case(_meta(lambda b: b"hello\n"), "rosbag2_bagfile_information",
                                           where="metadata.yaml"))
case_bag_metadata_version_text = case(bag_case(_meta_replace("  version: 8", "  version: eight")))
case_bag_metadata_version_future = case(bag_case(_meta_replace("  version: 8", "  version: 99")))
case_bag_metadata_unknown_storage = case(bag_case(_meta_replace("storage_identifier: sqlite3",
                                                                "storage_identifier: floppy")))
case_bag_metadata_files_not_a_list = case(bag_case(_meta_replace("  relative_file_paths:\n  - bag.db3",
                                                                 "  relative_file_paths: 17")))
case_bag_metadata_duration_text = case(bag_case(_meta_replace("    nanoseconds: ", "    nanoseconds: soon #")))
case_bag_metadata_topics_wrong_type = case(bag_case(_meta_replace("      type: std_msgs/msg/Float64MultiArray",
                                                                  "      type: 12")))


@case
def case_bag_metadata_is_a_folder(d):
    p = good_bag(d / "in")
    (p / "metadata.yaml").unlink()
    (p / "metadata.yaml").mkdir()
    return Case(ingest(d, p), str(p / "metadata.yaml"), ())


case_bag_db_missing = case(bag_case(_db3(lambda f: f.unlink())))
case_bag_db_empty = case(bag_case(_db3(lambda f: f.write_bytes(b""))))
case_bag_db_garbage = case(bag_case(_db3(lambda f: f.write_bytes(bytes(range(256)) * 64))))
case_bag_db_truncated = case(bag_case(_db3(lambda f: f.write_bytes(f.read_bytes()[: f.stat().st_size // 2]))))
case_bag_index_out_of_range = case(bag_case(lambda p: None, "psi", "cannot read field",
                                            extra=("system.logs.signals.psi.index=40",)))
case_bag_unknown_field = case(bag_case(lambda p: None, "X", "cannot read field",
                                       extra=("system.logs.signals.X.field=nosuch",)))
case_bag_missing_topic = case(bag_case(lambda p: None, "missing topic", "/segway/nosuch",
                                       extra=("system.logs.signals.u_left.topic=/segway/nosuch",)))


CASES.update({k.removeprefix("case_"): v for k, v in dict(globals()).items() if k.startswith("case_")})


# --- configs -----------------------------------------------------------------------------------
TINY = ["system.datasets.phase.n=4", "system.datasets.swingup.n=4"]


def config_case(where: str, *overrides: str, system: str = "pendulum", keywords=()):
    def build(d: Path) -> Case:
        (d / "in").mkdir()
        args = ["stage=collect", f"system={system}", f"paths.data={d}/data", f"paths.reports={d}/reports",
                *(TINY if system == "pendulum" else ()), *overrides]
        return Case(args, where, tuple(keywords))
    return build


CONFIG_CASES = {
    "unknown_top_level_key": ("foo", "+foo=1"),
    "unknown_nested_key": ("system.datasets.phase.nn", "system.datasets.phase.nn=3"),
    "unknown_key_force_added": ("mpc.horizn", "+mpc.horizn=3"),
    "misspelled_group": ("mpc=pendulm", "mpc=pendulm"),
    "override_syntax": ("mpc.Q=[1", "mpc.Q=[1"),
    "wrong_type_int": ("mpc.horizon", "mpc.horizon=abc"),
    "wrong_type_float_for_int": ("model.restarts", "model.restarts=1.5"),
    "wrong_type_list_for_scalar": ("mpc.horizon", "mpc.horizon=[1,2]"),
    "wrong_type_scalar_for_list": ("mpc.Q", "mpc.Q=3"),
    "wrong_type_bool": ("report.rerun", "report.rerun=maybe"),
    "wrong_type_dict_for_list": ("mpc.u_lo", "mpc.u_lo={a: 1}"),
    "enum_typo_cluster": ("system.datasets.swingup.cluster", "system.datasets.swingup.cluster=agglomerativ"),
    "enum_typo_method": ("system.datasets.swingup.method", "system.datasets.swingup.method=uniformm"),
    "enum_typo_kind": ("system.closed_loop.kind", "system.closed_loop.kind=hld"),
    "enum_typo_stage": ("stage.name", "stage.name=colect"),
    "enum_typo_fit_engine": ("model.engine", "model.engine=closedform"),
    "negative_period": ("system.datasets.phase.period", "system.datasets.phase.period=-0.01"),
    "zero_period": ("system.datasets.swingup.period", "system.datasets.swingup.period=0"),
    "nan_period": ("system.datasets.swingup.period", "system.datasets.swingup.period=nan"),
    "inf_period": ("system.datasets.swingup.period", "system.datasets.swingup.period=inf"),
    "period_off_the_grid": ("system.datasets.swingup.period", "system.datasets.swingup.period=0.00015"),
    "negative_physics_dt": ("system.physics_dt", "system.physics_dt=-1e-4"),
    "zero_horizon": ("mpc.horizon", "mpc.horizon=0"),
    "negative_horizon": ("mpc.horizon", "mpc.horizon=-3"),
    "zero_count": ("system.datasets.phase.n", "system.datasets.phase.n=0"),
    "negative_restarts": ("model.restarts", "model.restarts=-1"),
    "zero_workers": ("workers", "workers=0"),
    "negative_seed": ("seed", "seed=-1"),
    "crossed_input_bounds": ("system.datasets.swingup.input_low[0]", "system.datasets.swingup.input_low=[1.0]",
                             "system.datasets.swingup.input_high=[-1.0]"),
    "crossed_mpc_bounds": ("mpc.u_lo[0]", "mpc.u_lo=[0.5]", "mpc.u_hi=[-0.5]"),
    "crossed_phase_bounds": ("system.phase.low[0]", "system.phase.low=[4.0,-5.0]"),
    "wrong_length_Q": ("mpc.Q", "mpc.Q=[1.0,2.0,3.0]"),
    "wrong_length_state_low": ("system.datasets.phase.state_low", "system.datasets.phase.state_low=[0.0]"),
    "wrong_length_x0": ("system.closed_loop.x0", "system.closed_loop.x0=[0.0,0.0,0.0]"),
    "wrong_length_sensor_noise": ("system.sensor_noise_std", "system.sensor_noise_std=[0.1]"),
    "nan_in_weights": ("mpc.Q", "mpc.Q=[nan,1.0]"),
    "negative_weight": ("mpc.R[0]", "mpc.R=[-1.0]"),
    "nan_trust_region": ("mpc.trust_u", "mpc.trust_u=nan"),
    "negative_qp_tolerance": ("mpc.qp.eps_abs", "mpc.qp.eps_abs=-1"),
    "missing_required_value": ("system.closed_loop.x0", "system.closed_loop.x0=???"),
    "missing_required_physics_dt": ("system.physics_dt", "system.physics_dt=null"),
    "interpolation_to_nowhere": ("paths.data", "paths.data=${nosuch}"),
    "bad_name_dotdot": ("system.name", "system.name=../../x"),
    "bad_name_slash": ("system.name", "system.name=a/b"),
    "bad_name_absolute": ("system.name", "system.name=/tmp/x"),
    "bad_name_empty": ("system.name", "system.name=''"),
    "bad_name_space": ("system.name", "system.name='a b'"),
    "empty_data_path": ("paths.data", "paths.data=''"),
    "unknown_dataset_reference": ("system.closed_loop.dataset", "system.closed_loop.dataset=nosuch"),
    "unknown_gp_input": ("system.datasets.swingup.gp_inputs", "system.datasets.swingup.gp_inputs=[theta,nosuch]"),
    "repeated_model": ("system.closed_loop.models", "system.closed_loop.models=[gp,gp]"),
    "unknown_model": ("system.closed_loop.models", "system.closed_loop.models=[gp,tru]"),
    "agglomerative_without_clusters": ("system.datasets.swingup.n_clusters",
                                       "system.datasets.swingup.cluster=agglomerative"),
    "zero_clusters": ("system.datasets.swingup.n_clusters", "system.datasets.swingup.cluster=agglomerative",
                      "system.datasets.swingup.n_clusters=0"),
    "lengthscale_band_wrong_length": ("model.lengthscale_bounds.affine", "model.lengthscale_bounds.affine=[0.1]"),
    "empty_bench_grid": ("bench.M", "bench.M=[]"),
    "chain_contains_all": ("stage.chain", "stage.chain=[collect,all]"),
    "inf_duration": ("system.closed_loop.duration_s", "system.closed_loop.duration_s=inf"),
}
SEGWAY_CONFIG_CASES = {
    "logs_enum_typo": ("system.logs.commands", "system.logs.commands=avg"),
    "logs_zero_time_scale": ("system.logs.time_scale", "system.logs.time_scale=0"),
    "logs_max_gap_below_split": ("system.logs.max_gap_s", "system.logs.max_gap_s=0.1"),
    "logs_crossed_plausible": ("system.logs.plausible.psi", "system.logs.plausible.psi=[1.0,0.0]"),
    "logs_plausible_one_value": ("system.logs.plausible.psi", "system.logs.plausible.psi=[1.0]"),
    "logs_zero_scale": ("system.logs.signals.psi.scale", "system.logs.signals.psi.scale=0"),
    "logs_negative_index": ("system.logs.signals.psi.index", "system.logs.signals.psi.index=-1"),
    "logs_unknown_signal": ("system.logs.signals", "+system.logs.signals.nosuch.column=a"),
    "logs_unknown_signal_key": ("system.logs.signals.psi.colum", "+system.logs.signals.psi.colum=a"),
    "logs_empty_file_name": ("system.logs.files[0]", "system.logs.files=['']"),
    "twin_output_absolute": ("system.twin.outputs[0]", "system.twin.outputs=[/tmp/x.csv]"),
    "twin_output_dotdot": ("system.twin.outputs[0]", "system.twin.outputs=[../x.csv]"),
    "offline_zero_horizon": ("system.offline.horizons[0]", "system.offline.horizons=[0]"),
    "goal_not_a_pair": ("system.closed_loop.goals[0]", "system.closed_loop.goals=[[1.0,2.0,3.0]]"),
    "pitch_not_a_state": ("system.closed_loop.pitch", "system.closed_loop.pitch=nosuch"),
    "robustness_negative_impulse": ("system.robustness.push_impulse", "system.robustness.push_impulse=-1"),
}
for _name, (_where, *_ov) in CONFIG_CASES.items():
    CASES[f"config_{_name}"] = config_case(_where, *_ov)
for _name, (_where, *_ov) in SEGWAY_CONFIG_CASES.items():
    CASES[f"config_{_name}"] = config_case(_where, *_ov, system="segway_hw")


# --- artifacts ---------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def collected(tmp_path_factory) -> Path:
    """A tiny pendulum collect: <root>/pendulum/collect/{phase,swingup}.parquet."""
    root = tmp_path_factory.mktemp("collected")
    result = run_main("stage=collect", "system=pendulum", f"paths.data={root}", f"paths.reports={root}/reports",
                      *TINY)
    assert result.code == 0, result
    return root / "pendulum" / "collect"


COLLECTED: list[Path] = []  # set by the test from the fixture (the builders take only the folder)


def artifact_case(stage: str, folder: str, edit, *keywords, dataset: str = "swingup", extra=()):
    """``stage`` on pendulum, reading ``<data>/pendulum/<folder>/`` (the collected transitions
    copied there, and into collect/ for fit: gp_select scores on the collected rows), with
    ``edit(path)`` applied to ``dataset``'s artifact."""
    def build(d: Path) -> Case:
        target_dir = d / "data" / "pendulum" / folder
        for copy_to in {target_dir, *([d / "data" / "pendulum" / "collect"] if stage == "fit" else [])}:
            copy_to.mkdir(parents=True, exist_ok=True)
            for src in COLLECTED[0].glob("*.parquet"):
                shutil.copyfile(src, copy_to / src.name)
        target = target_dir / f"{dataset}.parquet"
        edit(target)
        args = [f"stage={stage}", "system=pendulum", f"paths.data={d}/data", f"paths.reports={d}/reports",
                *TINY, "model.restarts=1", "model.max_iter=5", *extra]
        return Case(args, str(target), keywords)
    return build


def _art(path: Path) -> artifacts.Artifact:
    return artifacts.read_artifact(path, artifacts.TRANSITIONS)


def _rewrite_artifact(path: Path, frame: pl.DataFrame, meta: dict | None = None, schema=artifacts.TRANSITIONS):
    art = _art(path)
    path.unlink()
    artifacts.write_artifact(path, frame, schema, config={}, meta=art.meta if meta is None else meta)


def _with_metadata(path: Path, raw: bytes | None) -> None:
    table = pq.read_table(path)
    metadata = dict(table.schema.metadata or {})
    if raw is None:
        metadata.pop(artifacts.METADATA_KEY, None)
    else:
        metadata[artifacts.METADATA_KEY] = raw
    pq.write_table(table.replace_schema_metadata(metadata), path)


def _provenance(path: Path, **changes) -> bytes:
    doc = json.loads(pq.read_table(path).schema.metadata[artifacts.METADATA_KEY])
    doc.update(changes)
    return json.dumps(doc).encode()


def _poison(column: str, value: float):
    def edit(path: Path):
        art = _art(path)
        values = artifacts.to_numpy(art.frame, column).copy()
        values[1, 0] = value
        _rewrite_artifact(path, art.frame.with_columns(artifacts.array_column(values).alias(column)))
    return edit


def _frame_edit(fn):
    return lambda path: _rewrite_artifact(path, fn(_art(path).frame))


def _meta_edit(**changes):
    return lambda path: _rewrite_artifact(path, _art(path).frame, {**_art(path).meta, **changes})


ARTIFACT_CASES = {
    "missing": (lambda p: p.unlink(), "artifact not found"),
    "empty_file": (lambda p: p.write_bytes(b""), "parquet"),
    "truncated": (lambda p: p.write_bytes(p.read_bytes()[: p.stat().st_size // 2]), "parquet"),
    "garbage": (lambda p: p.write_bytes(bytes(range(256)) * 16), "parquet"),
    "a_folder": (lambda p: (p.unlink(), p.mkdir()), ()),
    "csv_named_parquet": (lambda p: p.write_text("x,u,x_next\n1,2,3\n"), "parquet"),
    "plain_parquet_no_provenance": (lambda p: _with_metadata(p, None), "provenance"),
    "provenance_not_json": (lambda p: _with_metadata(p, b"{not json"), ()),
    "provenance_a_list": (lambda p: _with_metadata(p, b"[1, 2]"), ()),
    "provenance_meta_a_list": (lambda p: _with_metadata(p, _provenance(p, meta=[1])), ()),
    "other_schema": (lambda p: _with_metadata(p, _provenance(p, schema="gp_model")), "schema"),
    "other_version": (lambda p: _with_metadata(p, _provenance(p, version=99)), "schema"),
    "missing_column": (lambda p: (lambda a: _with_metadata(_write_plain(p, a.frame.drop("x_next")),
                                                           json.dumps(a.provenance).encode()))(_art(p)),
                       "missing column"),
    "wrong_dtype": (lambda p: (lambda a: _with_metadata(
        _write_plain(p, a.frame.with_columns(pl.col("source_row").cast(pl.Float64))),
        json.dumps(a.provenance).encode()))(_art(p)), "source_row"),
    "other_system_names": (_meta_edit(state_names=["X", "Y"]), "another system"),
    "other_system_width": (lambda p: (lambda a: _rewrite_artifact(p, artifacts.transitions_frame(
        np.zeros((3, 7)), np.zeros((3, 2)), np.zeros((3, 7)), np.arange(3)),
        {k: v for k, v in a.meta.items() if k not in ("state_names", "input_names")}))(_art(p)), "another system"),
    "nan_in_x": (_poison("x", np.nan), "not finite"),
    "inf_in_u": (_poison("u", np.inf), "not finite"),
    "nan_in_x_next": (_poison("x_next", np.nan), "not finite"),
    "no_rows": (_frame_edit(lambda f: f.head(0)), ()),
}


def _write_plain(path: Path, frame: pl.DataFrame) -> Path:
    frame.write_parquet(path)
    return path


for _name, (_edit, *_kw) in ARTIFACT_CASES.items():
    _kw = tuple(k for k in _kw if isinstance(k, str))
    CASES[f"cluster_{_name}"] = artifact_case("cluster", "collect", _edit, *_kw)
for _name in ("missing", "truncated", "other_schema", "other_system_names", "nan_in_x", "no_rows"):
    _edit, *_kw = ARTIFACT_CASES[_name]
    CASES[f"fit_{_name}"] = artifact_case("fit", "cluster", _edit, *tuple(k for k in _kw if isinstance(k, str)))


# --- the test ----------------------------------------------------------------------------------
@pytest.mark.parametrize("name", list(CASES))
def test_malformed_input_is_one_line_exit_2_nothing_written_input_untouched(tmp_path, collected, name):
    COLLECTED[:] = [collected]
    built = CASES[name](tmp_path)
    before = state(tmp_path)
    result = run_main(*built.args)
    assert result.code == 2, f"exit {result.code}\nstdout:\n{result.stdout[-2000:]}\nstderr:\n{result.stderr[-3000:]}"
    line = assert_one_error_line(result.stderr)
    assert built.where in line, line
    for word in built.keywords:
        assert word.lower() in line.lower(), f"{word!r} not in {line!r}"
    assert state(tmp_path) == before  # nothing written or removed, every input byte- and mtime-identical


@pytest.mark.parametrize("which", ["csv", "bag", "cluster"])
def test_the_corpus_inputs_work_when_whole(tmp_path, collected, which):
    """The controls: unedited, the same runs succeed and write (so the cases above can fail)."""
    if which == "cluster":
        COLLECTED[:] = [collected]
        built = artifact_case("cluster", "collect", lambda p: None)(tmp_path)
        out = tmp_path / "data" / "pendulum" / "cluster" / "swingup.parquet"
    else:
        log = good_csv(tmp_path / "in") if which == "csv" else good_bag(tmp_path / "in")
        built = Case(ingest(tmp_path, log), "")
        out = tmp_path / "data" / "segway_hw" / "collect" / "robustness.parquet"
    result = run_main(*built.args)
    assert result.code == 0 and result.stderr == "", result
    assert out.is_file()
