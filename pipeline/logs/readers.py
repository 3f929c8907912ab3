"""Log readers: CSV, Parquet (wide tables), MCAP (JSON messages), ROS 2 bags (rosbags).

A *mapping* names, for every state and input, where it lives in the log:

- tables (CSV, Parquet): ``column`` (one row per time stamp in ``time_column``; an empty cell
  means "no sample of this signal at this time", so signals may have different rates);
- messages (MCAP, ROS 2 bag): ``topic``, a dotted ``field`` path in the message and an optional
  ``index`` into an array field; the time is the message's log time.

Values are multiplied by ``scale`` (to SI units) and times by ``time_scale`` (to seconds).
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import polars as pl

from pipeline.logs.signals import LogError, Signal, check_signal


@dataclass(frozen=True)
class SignalSource:
    column: str | None = None
    topic: str | None = None
    field: str = "data"
    index: int | None = None
    scale: float = 1.0


def detect_format(path: Path) -> str:
    if path.is_dir() and (path / "metadata.yaml").exists():
        return "rosbag2"
    suffix = path.suffix.lower()
    if suffix in (".csv", ".parquet", ".mcap"):
        if not path.is_file():
            raise LogError(f"{path}: a {suffix} log must be a file, this is a folder")
        return suffix[1:]
    raise LogError(f"{path}: unknown log format (expected .csv, .parquet, .mcap or a ROS 2 bag directory)")


def read_signals(path: str | Path, mapping: Mapping[str, SignalSource], *, time_column: str = "t",
                 time_scale: float = 1.0, plausible: Mapping[str, tuple[float, float]] | None = None,
                 angles: Mapping[str, float | None] | None = None) -> dict[str, Signal]:
    """Every mapped signal of the log at ``path``, validated (see :mod:`pipeline.logs.signals`);
    ``angles`` maps each angle signal to its plausible |rate| [rad/s] (None: unknown)."""
    path = Path(path)
    if not path.exists():
        raise LogError(f"{path}: log file not found")
    fmt = detect_format(path)
    if fmt != "rosbag2" and path.stat().st_size == 0:
        raise LogError(f"{path}: empty file")
    plausible, angles = plausible or {}, angles or {}
    if fmt in ("csv", "parquet"):
        frame = _read_table(path, fmt)
        return _table_signals(path, frame, mapping, time_column, time_scale, plausible, angles)
    raw = _read_mcap(path, mapping) if fmt == "mcap" else _read_rosbag2(path, mapping)
    out = {}
    for name, (t_ns, vals) in raw.items():
        src = mapping[name]
        out[name] = check_signal(str(path), name, np.asarray(t_ns, dtype=np.float64) * 1e-9 * time_scale,
                                 np.asarray(vals, dtype=np.float64) * src.scale, "message", plausible.get(name),
                                 name in angles, angles.get(name))
    return out


def _first_line(exc: BaseException) -> str:
    """A parser's message, which may run over several lines, cut to its first."""
    text = str(exc).strip()
    return text.splitlines()[0] if text else type(exc).__name__


# --- tables ----------------------------------------------------------------------------------
def _check_csv_rows(path: Path) -> None:
    """Every line has the header's number of fields (polars pads a short, truncated row)."""
    with open(path, "rb") as stream:
        lines = stream.read().decode("utf-8", errors="replace").splitlines()
    if not lines:
        return
    width = lines[0].count(",")
    for k, line in enumerate(lines[1:]):
        if line.strip() and line.count(",") != width:
            raise LogError(f"{path}: row {k} (line {k + 2}): {line.count(',') + 1} fields, the header has {width + 1} "
                           "(truncated or malformed line)")


def _read_table(path: Path, fmt: str) -> pl.DataFrame:
    if fmt == "csv":
        _check_csv_rows(path)
    try:
        if fmt == "csv":
            frame = pl.read_csv(path, infer_schema_length=None)
        else:
            frame = pl.read_parquet(path)
    except Exception as exc:  # polars/pyarrow raise many types for malformed files
        raise LogError(f"{path}: truncated or malformed {fmt.upper()} file ({_first_line(exc)})") from None
    if frame.height == 0:
        raise LogError(f"{path}: no rows")
    return frame


def _numeric_column(path: Path, frame: pl.DataFrame, column: str) -> np.ndarray:
    if column not in frame.columns:
        raise LogError(f"{path}: missing column '{column}' (has: {', '.join(frame.columns)})")
    series = frame[column]
    if series.null_count() == len(series):
        return np.full(len(series), np.nan)  # an empty column: no samples (reported by the caller)
    if not series.dtype.is_numeric():
        # Text: either numbers spelled as polars does not parse them ("nan", "Inf"), which the
        # finiteness check then reports at their row, or a cell that is not a number at all.
        as_float = series.cast(pl.Float64, strict=False)
        bad = (as_float.is_null() & series.is_not_null()).to_numpy()
        if bad.any():
            row = int(np.flatnonzero(bad)[0])
            raise LogError(f"{path}: {column} row {row}: expected a number, found {series[row]!r}")
        series = as_float
    return series.cast(pl.Float64).to_numpy()  # nulls become NaN


def _table_signals(path, frame, mapping, time_column, time_scale, plausible, angles) -> dict[str, Signal]:
    t_all = _numeric_column(path, frame, time_column) * time_scale
    missing_t = np.flatnonzero(np.isnan(t_all))
    if missing_t.size:
        raise LogError(f"{path}: {time_column} row {missing_t[0]}: missing or NaN timestamp")
    nulls = {c: frame[c].is_null().to_numpy() for c in frame.columns}
    out = {}
    for name, src in mapping.items():
        if src.column is None:
            raise LogError(f"{path}: signal '{name}' has no 'column' in the log mapping")
        values = _numeric_column(path, frame, src.column)
        present = ~nulls[src.column]
        rows = np.flatnonzero(present)
        if rows.size == 0:
            raise LogError(f"{path}: {src.column}: no samples")
        # Report positions as file rows; check_signal sees only present samples.
        try:
            sig = check_signal(str(path), src.column, t_all[rows], values[rows] * src.scale, "row",
                               plausible.get(name), name in angles, angles.get(name))
        except LogError as exc:
            raise LogError(_to_file_rows(str(exc), rows)) from None
        out[name] = sig
    return out


def _to_file_rows(message: str, rows: np.ndarray) -> str:
    """Rewrite 'row k' (k among present samples) as the file row index."""
    import re

    def repl(match):
        k = int(match.group(1))
        return f"row {rows[k] if k < rows.size else k}"

    return re.sub(r"row (\d+)", repl, message, count=1)


# --- messages --------------------------------------------------------------------------------
def _extract(msg, src: SignalSource, where: str):
    value = msg
    for part in src.field.split("."):
        value = value[part] if isinstance(value, dict) else getattr(value, part)
    if src.index is not None:
        value = value[src.index]
    return float(value)


def _collect(messages, mapping: Mapping[str, SignalSource], source: str):
    by_topic: dict[str, list[str]] = {}
    for name, src in mapping.items():
        if src.topic is None:
            raise LogError(f"{source}: signal '{name}' has no 'topic' in the log mapping")
        by_topic.setdefault(src.topic, []).append(name)
    out = {name: ([], []) for name in mapping}
    seen = set()
    for k, (topic, t_ns, msg) in enumerate(messages):
        seen.add(topic)
        for name in by_topic.get(topic, ()):
            try:
                value = _extract(msg, mapping[name], f"message {k}")
            except (KeyError, AttributeError, IndexError, TypeError, ValueError) as exc:
                raise LogError(f"{source}: {name} message {k} on {topic}: cannot read field "
                               f"'{mapping[name].field}'[{mapping[name].index}] ({exc})") from None
            out[name][0].append(t_ns)
            out[name][1].append(value)
    for topic, names in by_topic.items():
        if topic not in seen:
            raise LogError(f"{source}: missing topic '{topic}' (needed for {', '.join(names)})")
    return out


def _read_mcap(path: Path, mapping) -> dict:
    from mcap.reader import make_reader

    topics = sorted({src.topic for src in mapping.values() if src.topic})
    try:
        with open(path, "rb") as stream:
            reader = make_reader(stream)

            def messages():
                for schema, channel, message in reader.iter_messages(topics=topics):
                    if channel.message_encoding != "json":
                        raise LogError(f"{path}: topic {channel.topic}: message encoding "
                                       f"'{channel.message_encoding}' (this reader takes JSON; use a ROS 2 "
                                       "bag directory for CDR messages)")
                    yield channel.topic, message.log_time, json.loads(message.data)

            return _collect(messages(), mapping, str(path))
    except LogError:
        raise
    except Exception as exc:
        raise LogError(f"{path}: truncated or malformed MCAP file ({type(exc).__name__}: {_first_line(exc)})") from None


def _check_bag_metadata(path: Path) -> None:
    """``metadata.yaml`` parses as YAML and holds ``rosbag2_bagfile_information`` (one line if not)."""
    import yaml

    meta = path / "metadata.yaml"
    try:
        doc = yaml.safe_load(meta.read_bytes().decode("utf-8"))
    except UnicodeDecodeError as exc:
        raise LogError(f"{meta}: not UTF-8 text (byte {exc.start})") from None
    except OSError as exc:
        raise LogError(f"{meta}: cannot be read ({exc.strerror or type(exc).__name__})") from None
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark is not None else ""
        problem = getattr(exc, "problem", None) or type(exc).__name__
        raise LogError(f"{meta}: malformed YAML{where} ({problem})") from None
    if not isinstance(doc, dict) or not isinstance(doc.get("rosbag2_bagfile_information"), dict):
        raise LogError(f"{meta}: no 'rosbag2_bagfile_information' mapping: not a ROS 2 bag's metadata")


def _read_rosbag2(path: Path, mapping) -> dict:
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    _check_bag_metadata(path)
    try:
        with AnyReader([path], default_typestore=get_typestore(Stores.ROS2_HUMBLE)) as reader:
            topics = {src.topic for src in mapping.values()}
            conns = [c for c in reader.connections if c.topic in topics]

            def messages():
                for conn, t_ns, raw in reader.messages(connections=conns):
                    yield conn.topic, t_ns, reader.deserialize(raw, conn.msgtype)

            return _collect(messages(), mapping, str(path))
    except LogError:
        raise
    except Exception as exc:
        raise LogError(f"{path}: truncated or malformed ROS 2 bag ({type(exc).__name__}: {_first_line(exc)})") from None
