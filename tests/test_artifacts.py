"""Artifact IO: round trips, byte-identical writes, schema errors, atomic failure."""

from __future__ import annotations

import json

import numpy as np
import polars as pl
import pyarrow.parquet as pq
import pytest

from pipeline import artifacts
from pipeline.artifacts import (AFFINE_GRID, GP_MODEL, TRANSITIONS, Schema, array_column, read_artifact,
                                to_numpy, write_artifact, write_atomic, write_json_atomic)
from pipeline.errors import ArtifactError, PipelineError

META = {"system": "pendulum", "dataset": "phase", "period": 0.01, "state_names": ["theta", "theta_dot"],
        "nested": {"a": [1, 2.5, None], "b": True}}
CONFIG = {"seed": 0, "dataset": {"n": 5}}


def _transitions(n=5, seed=0):
    rng = np.random.default_rng(seed)
    x, u, x_next = rng.standard_normal((n, 2)), rng.standard_normal((n, 1)), rng.standard_normal((n, 2))
    rows = np.arange(n) * 3
    frame = pl.DataFrame({"x": array_column(x), "u": array_column(u), "x_next": array_column(x_next),
                          "source_row": pl.Series(rows, dtype=pl.Int64)})
    return frame, x, u, x_next, rows


def test_transitions_round_trip(tmp_path):
    frame, x, u, x_next, rows = _transitions()
    path = write_artifact(tmp_path / "t.parquet", frame, TRANSITIONS, config=CONFIG, meta=META)
    art = read_artifact(path, TRANSITIONS)
    for column, values in (("x", x), ("u", u), ("x_next", x_next)):
        back = to_numpy(art.frame, column)
        assert back.shape == values.shape and back.dtype == np.float64
        np.testing.assert_array_equal(back, values)
    np.testing.assert_array_equal(art.frame["source_row"].to_numpy(), rows)
    assert art.meta == META
    assert art.provenance["schema"] == "transitions" and art.provenance["version"] == 1
    assert art.provenance["config_hash"] == artifacts.sha256_json(CONFIG)
    assert art.provenance["inputs"] == {}
    assert art.path == path


def test_matrix_column_round_trip(tmp_path):
    """(rows, n, m) matrices come back with their shape (AFFINE_GRID's A, B, A_c, ...)."""
    rng = np.random.default_rng(1)
    n = 4
    arrays = {c: rng.standard_normal((n, 2)) for c in ("x", "C", "C_c", "xdot_est", "xdot_true")}
    arrays["u"] = rng.standard_normal((n, 1))
    mats = {"A": rng.standard_normal((n, 2, 2)), "A_c": rng.standard_normal((n, 2, 2)),
            "B": rng.standard_normal((n, 2, 1)), "B_c": rng.standard_normal((n, 2, 1))}
    frame = pl.DataFrame({**{c: array_column(v) for c, v in {**arrays, **mats}.items()},
                          "error": pl.Series(rng.random(n), dtype=pl.Float64)})
    art = read_artifact(write_artifact(tmp_path / "g.parquet", frame, AFFINE_GRID, config={}), AFFINE_GRID)
    for c, v in {**arrays, **mats}.items():
        back = to_numpy(art.frame, c)
        assert back.shape == v.shape, c
        np.testing.assert_array_equal(back, v)


def test_inputs_are_hashed(tmp_path):
    src = tmp_path / "in.bin"
    src.write_bytes(b"abc")
    frame = _transitions()[0]
    art = read_artifact(write_artifact(tmp_path / "t.parquet", frame, TRANSITIONS, config={}, inputs=[src]),
                        TRANSITIONS)
    # sha256("abc")
    assert art.provenance["inputs"] == {
        src.as_posix(): "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad"}


def test_same_inputs_give_identical_bytes(tmp_path):
    frame = _transitions()[0]
    a = write_artifact(tmp_path / "a.parquet", frame, TRANSITIONS, config=CONFIG, meta=META)
    b = write_artifact(tmp_path / "b.parquet", _transitions()[0], TRANSITIONS, config=dict(CONFIG),
                       meta=json.loads(json.dumps(META)))
    assert a.read_bytes() == b.read_bytes()
    c = write_artifact(tmp_path / "c.parquet", frame, TRANSITIONS, config={**CONFIG, "seed": 1}, meta=META)
    assert c.read_bytes() != a.read_bytes()  # the config hash is in the file


def test_wrong_schema_names_file_and_both_schemas(tmp_path):
    frame = _transitions()[0]
    path = write_artifact(tmp_path / "t.parquet", frame, TRANSITIONS, config={})
    with pytest.raises(ArtifactError) as info:
        read_artifact(path, GP_MODEL)
    message = str(info.value)
    assert str(path) in message
    assert "'gp_model'" in message and "'transitions'" in message
    assert isinstance(info.value, PipelineError)


def test_wrong_version_is_rejected(tmp_path):
    frame = _transitions()[0]
    v2 = Schema("transitions", 2, dict(TRANSITIONS.columns))
    path = write_artifact(tmp_path / "t.parquet", frame, v2, config={})
    with pytest.raises(ArtifactError, match=r"expected schema 'transitions' v1, found 'transitions' v2"):
        read_artifact(path, TRANSITIONS)


def test_missing_column(tmp_path):
    frame = _transitions()[0].drop("u")
    partial = Schema("transitions", 1, {"x": "array", "x_next": "array", "source_row": "i64"})
    path = write_artifact(tmp_path / "t.parquet", frame, partial, config={})
    with pytest.raises(ArtifactError) as info:
        read_artifact(path, TRANSITIONS)
    assert str(path) in str(info.value) and "missing column 'u'" in str(info.value)


def test_missing_file(tmp_path):
    path = tmp_path / "nope" / "t.parquet"
    with pytest.raises(ArtifactError, match="artifact not found") as info:
        read_artifact(path, TRANSITIONS)
    assert str(path) in str(info.value)


def test_not_parquet_and_not_ours(tmp_path):
    junk = tmp_path / "junk.parquet"
    junk.write_bytes(b"not parquet at all")
    with pytest.raises(ArtifactError, match="not a readable Parquet file") as info:
        read_artifact(junk, TRANSITIONS)
    assert str(junk) in str(info.value)
    foreign = tmp_path / "foreign.parquet"
    pq.write_table(_transitions()[0].to_arrow(), foreign)
    with pytest.raises(ArtifactError, match="no diffgp provenance"):
        read_artifact(foreign, TRANSITIONS)


def _listing(directory):
    return sorted(p.name for p in directory.iterdir())


def test_schema_violation_writes_nothing(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    (out / "keep.txt").write_text("x")
    bad = _transitions()[0].drop("source_row")
    with pytest.raises(ArtifactError, match="missing column 'source_row'"):
        write_artifact(out / "t.parquet", bad, TRANSITIONS, config={})
    wrong_dtype = _transitions()[0].with_columns(pl.col("source_row").cast(pl.Float64))
    with pytest.raises(ArtifactError, match="'source_row' has dtype"):
        write_artifact(out / "t.parquet", wrong_dtype, TRANSITIONS, config={})
    assert _listing(out) == ["keep.txt"]


def test_failing_write_leaves_no_file_and_keeps_the_old_one(tmp_path):
    good = write_artifact(tmp_path / "t.parquet", _transitions()[0], TRANSITIONS, config={})
    before = good.read_bytes()
    # meta that is not JSON-serialisable fails inside the write: no temp file, old bytes intact
    with pytest.raises(TypeError):
        write_artifact(good, _transitions(seed=1)[0], TRANSITIONS, config={}, meta={"bad": object()})
    assert _listing(tmp_path) == ["t.parquet"] and good.read_bytes() == before

    def crash(tmp):
        tmp.write_bytes(b"half")
        raise RuntimeError("disk full")

    with pytest.raises(RuntimeError, match="disk full"):
        write_atomic(tmp_path / "new.bin", crash)
    with pytest.raises(RuntimeError, match="disk full"):
        write_atomic(good, crash)
    assert _listing(tmp_path) == ["t.parquet"] and good.read_bytes() == before


def test_write_json_atomic_is_sorted_and_stable(tmp_path):
    write_json_atomic(tmp_path / "m.json", {"b": 1, "a": {"d": np.float64(0.5), "c": np.arange(2)}})
    text = (tmp_path / "m.json").read_text()
    assert json.loads(text) == {"a": {"c": [0, 1], "d": 0.5}, "b": 1}
    assert text.index('"a"') < text.index('"b"') and text.endswith("\n")


def test_array_column_rejects_1d():
    with pytest.raises(ValueError):
        array_column(np.zeros(3))
