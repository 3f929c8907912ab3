"""Log writers for the simulated twin and for tests: wide CSV, MCAP (JSON), ROS 2 bag (CDR).

Message logs carry two topics, ``/segway/state`` (``std_msgs/msg/Float64MultiArray``, data = the
state vector in the system's state order) and ``/segway/cmd`` (data = the input vector); each
message's log time is its time stamp in nanoseconds.
"""

from __future__ import annotations

import json
import shutil
import tempfile
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
import polars as pl

from pipeline.artifacts import write_atomic

STATE_TOPIC, INPUT_TOPIC = "/segway/state", "/segway/cmd"


def write_csv(path: Path, t: np.ndarray, columns: Mapping[str, np.ndarray], metadata: str = "") -> None:
    """A wide table: ``t`` [s] and one column per signal; NaN cells are written empty (no sample).

    ``metadata`` goes in leading ``#`` comment lines of a sidecar ``<path>.meta.json``.
    """
    frame = pl.DataFrame({"t": t, **{k: np.asarray(v, dtype=np.float64) for k, v in columns.items()}})
    frame = frame.with_columns([pl.when(pl.col(c).is_nan()).then(None).otherwise(pl.col(c)).alias(c)
                                for c in columns])
    write_atomic(path, lambda tmp: frame.write_csv(tmp))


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
                writer.add_metadata("diffgp", dict(metadata))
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
    ``diffgp.json`` beside the bag's own files.
    """
    from rosbags.rosbag2 import Writer
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_HUMBLE)
    Array = store.types["std_msgs/msg/Float64MultiArray"]
    Layout = store.types["std_msgs/msg/MultiArrayLayout"]
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp_root = Path(tempfile.mkdtemp(prefix=f".{path.name}.", dir=path.parent))
    try:
        bag = tmp_root / path.name
        with Writer(bag, version=8) as writer:
            conns = {topic: writer.add_connection(topic, Array.__msgtype__, typestore=store)
                     for topic in (STATE_TOPIC, INPUT_TOPIC)}
            events = sorted([(ti, STATE_TOPIC, row) for ti, row in zip(t_state, states)]
                            + [(ti, INPUT_TOPIC, row) for ti, row in zip(t_cmd, cmds)], key=lambda e: e[0])
            for ti, topic, row in events:
                msg = Array(layout=Layout(dim=[], data_offset=0), data=np.asarray(row, dtype=np.float64))
                writer.write(conns[topic], int(round(ti * 1e9)), store.serialize_cdr(msg, Array.__msgtype__))
        if metadata:
            (bag / "diffgp.json").write_text(json.dumps(dict(metadata), indent=2, sort_keys=True) + "\n")
        if path.exists():
            shutil.rmtree(path)
        bag.rename(path)
    finally:
        shutil.rmtree(tmp_root, ignore_errors=True)


def state_input_columns(state_names: Sequence[str], input_names: Sequence[str], states, cmds) -> dict:
    """Column dict for :func:`write_csv` from (n, nx) states and (n, nu) commands."""
    cols = {n: states[:, i] for i, n in enumerate(state_names)}
    cols.update({n: cmds[:, i] for i, n in enumerate(input_names)})
    return cols
