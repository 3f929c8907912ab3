"""Log writers for the simulated twin and for tests: wide CSV, MCAP (JSON), ROS 2 bag (CDR).

Message logs carry two topics, ``/segway/state`` (``std_msgs/msg/Float64MultiArray``, data = the
state vector in the system's state order) and ``/segway/cmd`` (data = the input vector); each
message's log time is its time stamp in nanoseconds.

Each log carries its ``metadata`` where a reader finds it (a CSV: the sidecar ``<stem>.meta.json``;
an MCAP: the ``diffgp`` metadata record; a bag: ``diffgp.json`` beside its files); that record is
also what :func:`may_overwrite` recognises before a log is replaced.
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
import polars as pl

from pipeline.artifacts import write_atomic, write_bytes_atomic, write_dir_atomic

STATE_TOPIC, INPUT_TOPIC = "/segway/state", "/segway/cmd"
MARKER = "diffgp"  # the MCAP metadata record's name; diffgp.json in a bag
BAG_MARKER = f"{MARKER}.json"


def _json(metadata: Mapping[str, str]) -> bytes:
    return (json.dumps(dict(metadata), indent=2, sort_keys=True) + "\n").encode()


def csv_sidecar(path: Path) -> Path:
    return Path(path).with_suffix(".meta.json")


def write_csv(path: Path, t: np.ndarray, columns: Mapping[str, np.ndarray],
              metadata: Mapping[str, str] | None = None) -> None:
    """A wide table: ``t`` [s] and one column per signal; NaN cells are written empty (no sample).

    ``metadata``, if given, goes in the sidecar ``<stem>.meta.json``.
    """
    frame = pl.DataFrame({"t": t, **{k: np.asarray(v, dtype=np.float64) for k, v in columns.items()}})
    frame = frame.with_columns([pl.when(pl.col(c).is_nan()).then(None).otherwise(pl.col(c)).alias(c)
                                for c in columns])
    write_atomic(path, lambda tmp: frame.write_csv(tmp))
    if metadata:
        write_bytes_atomic(csv_sidecar(path), _json(metadata))


def write_mcap_json(path: Path, t_state: np.ndarray, states: np.ndarray, t_cmd: np.ndarray, cmds: np.ndarray,
                    metadata: Mapping[str, str] | None = None) -> None:
    """An MCAP file with JSON messages ``{"data": [...]}`` on the two topics."""
    from mcap.writer import Writer

    def write(tmp: Path):
        with open(tmp, "wb") as stream:
            writer = Writer(stream)
            writer.start(profile="", library="diffgp")
            schema = writer.register_schema(name="Float64Array", encoding="jsonschema",
                                            data=json.dumps({"type": "object", "properties": {
                                                "data": {"type": "array", "items": {"type": "number"}}}}).encode())
            channels = {topic: writer.register_channel(topic=topic, message_encoding="json", schema_id=schema)
                        for topic in (STATE_TOPIC, INPUT_TOPIC)}
            if metadata:
                writer.add_metadata(MARKER, dict(metadata))
            for topic, ts, rows in ((STATE_TOPIC, t_state, states), (INPUT_TOPIC, t_cmd, cmds)):
                for ti, row in zip(ts, rows):
                    ns = int(round(ti * 1e9))
                    writer.add_message(channel_id=channels[topic], log_time=ns, publish_time=ns,
                                       data=json.dumps({"data": [float(v) for v in row]}).encode())
            writer.finish()

    write_atomic(path, write)


def write_rosbag2(path: Path, t_state: np.ndarray, states: np.ndarray, t_cmd: np.ndarray, cmds: np.ndarray,
                  metadata: Mapping[str, str] | None = None) -> None:
    """A ROS 2 bag directory (sqlite3 storage) with Float64MultiArray messages on the two topics.

    Written into a temporary directory and renamed into place; ``metadata`` goes in a
    ``diffgp.json`` beside the bag's own files. An existing ``path`` is replaced only if
    :func:`may_overwrite` allows it (else FileExistsError).
    """
    from rosbags.rosbag2 import Writer
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_HUMBLE)
    Array = store.types["std_msgs/msg/Float64MultiArray"]
    Layout = store.types["std_msgs/msg/MultiArrayLayout"]
    path = Path(path)

    def write(bag: Path):
        with Writer(bag, version=8) as writer:
            conns = {topic: writer.add_connection(topic, Array.__msgtype__, typestore=store)
                     for topic in (STATE_TOPIC, INPUT_TOPIC)}
            events = sorted([(ti, STATE_TOPIC, row) for ti, row in zip(t_state, states)]
                            + [(ti, INPUT_TOPIC, row) for ti, row in zip(t_cmd, cmds)], key=lambda e: e[0])
            for ti, topic, row in events:
                msg = Array(layout=Layout(dim=[], data_offset=0), data=np.asarray(row, dtype=np.float64))
                writer.write(conns[topic], int(round(ti * 1e9)), store.serialize_cdr(msg, Array.__msgtype__))
        if metadata:
            (bag / BAG_MARKER).write_bytes(_json(metadata))

    write_dir_atomic(path, write, replace=may_overwrite(path))


def _metadata(path: Path) -> dict | None:
    """The metadata record these writers put in or beside the log at ``path``, or None."""
    try:
        if path.is_dir():
            return json.loads((path / BAG_MARKER).read_text())
        if path.suffix.lower() == ".csv":
            return json.loads(csv_sidecar(path).read_text())
        if path.suffix.lower() == ".mcap":
            from mcap.reader import make_reader

            with open(path, "rb") as stream:
                return next((dict(m.metadata) for m in make_reader(stream).iter_metadata() if m.name == MARKER), None)
    except Exception:  # unreadable, not JSON, not MCAP: not ours
        return None
    return None


def _written_here(path: Path) -> bool:
    """A log these writers wrote: its metadata record, and (a bag) nothing but the bag's own
    files (``metadata.yaml``, ``diffgp.json`` and the storage files it lists)."""
    meta = _metadata(path)
    if not isinstance(meta, dict) or "source" not in meta:
        return False
    if not path.is_dir():
        return True
    import yaml

    try:
        info = yaml.safe_load((path / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
        own = {"metadata.yaml", BAG_MARKER, *info["relative_file_paths"]}
    except Exception:  # no or malformed metadata.yaml: not a bag of ours
        return False
    return {p.relative_to(path).as_posix() for p in path.rglob("*")} <= own


def may_overwrite(path: str | Path) -> bool:
    """May a log be written at ``path`` (format by suffix: .csv, .mcap, else a bag directory)
    without losing anything of the user's: nothing there, an empty folder for a bag, or a log
    these writers wrote (a CSV with its sidecar)."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in (".csv", ".mcap"):
        return not path.exists() or (path.is_dir() and (not any(path.iterdir()) or _written_here(path)))
    present = [p for p in ((path, csv_sidecar(path)) if suffix == ".csv" else (path,)) if p.exists()]
    return not present or (all(p.is_file() for p in present) and _written_here(path))


def state_input_columns(state_names: Sequence[str], input_names: Sequence[str], states, cmds) -> dict:
    """Column dict for :func:`write_csv` from (n, nx) states and (n, nu) commands."""
    cols = {n: states[:, i] for i, n in enumerate(state_names)}
    cols.update({n: cmds[:, i] for i, n in enumerate(input_names)})
    return cols
