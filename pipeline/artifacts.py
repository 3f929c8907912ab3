"""Artifact IO: Parquet schemas, provenance metadata and atomic writes, in one place.

Every artifact is a Parquet file whose file-level metadata holds one JSON document under
the key ``diffgp``::

    {"schema": name, "version": int, "config_hash": sha256, "inputs": {path: sha256},
     "meta": {...stage-specific, JSON-serialisable...}}

Nothing time- or host-dependent goes in, so identical inputs give identical bytes.
Writes go to a temporary file in the target directory and are renamed into place, so a
crash never leaves a half-written artifact. A temporary is named ``.<name>.<pid>-<hex>.tmp``;
one whose process is gone (a killed stage) is removed by the next write into its directory.
Files get the usual permissions (0666 less the umask).
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import re
import secrets
import shutil
import tempfile
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import polars as pl
import pyarrow.parquet as pq

from pipeline.errors import ArtifactError

METADATA_KEY = b"diffgp"


@dataclass(frozen=True)
class Schema:
    """A named, versioned table layout: required columns and their polars dtypes.

    Array dtypes may leave their width open (``None``): it is then checked against
    ``meta`` by the stage that reads it.
    """

    name: str
    version: int
    columns: Mapping[str, str]  # column -> "f64" | "i64" | "str" | "bool" | "array" | "matrix"

    def check(self, frame: pl.DataFrame, source: str) -> None:
        """Raise ArtifactError naming ``source`` if a required column is missing or mistyped."""
        for column, kind in self.columns.items():
            if column not in frame.columns:
                raise ArtifactError(f"{source}: missing column '{column}' (schema {self.name} v{self.version})")
            dtype = frame.schema[column]
            if not _dtype_matches(dtype, kind):
                raise ArtifactError(f"{source}: column '{column}' has dtype {dtype}, expected {kind}")


def _dtype_matches(dtype: pl.DataType, kind: str) -> bool:
    if kind == "f64":
        return dtype == pl.Float64
    if kind == "i64":
        return dtype == pl.Int64
    if kind == "str":
        return dtype == pl.String
    if kind == "bool":
        return dtype == pl.Boolean
    if kind == "array":
        return isinstance(dtype, pl.Array) and dtype.inner == pl.Float64
    if kind == "matrix":
        return isinstance(dtype, pl.Array) and isinstance(dtype.inner, pl.Array)
    raise ValueError(f"unknown column kind {kind!r}")


TRANSITIONS = Schema(
    "transitions", 1, {"x": "array", "u": "array", "x_next": "array", "source_row": "i64"}
)
GP_MODEL = Schema("gp_model", 1, {"s": "array", "y": "array"})
AFFINE_MODEL = Schema("affine_model", 1, {"s": "array", "y": "array"})  # the training set; W, b in meta
AFFINE_GRID = Schema(
    "affine_grid",
    1,
    {"x": "array", "u": "array", "A": "matrix", "B": "matrix", "C": "array",
     "A_c": "matrix", "B_c": "matrix", "C_c": "array",
     "xdot_est": "array", "xdot_true": "array", "error": "f64"},
)
CLOSED_LOOP = Schema(
    "closed_loop",
    1,
    {"step": "i64", "t": "f64", "x": "array", "u": "array", "x_next": "array",
     "x_pred_next": "array", "x_ref": "array", "goals_reached": "i64", "one_step_error": "f64",
     "plan_x": "matrix", "plan_u": "matrix",
     "status": "str"},
)
# v2: stop_reason (a run that stopped on a non-finite prediction has not fallen, yet lost its pushes)
PUSH_SWEEP = Schema("push_sweep", 2, {"impulse": "f64", "model": "str", "pushes": "i64",
                                      "pushes_survived": "i64", "fell": "bool", "stop_reason": "str"})
STEP_TIMING = Schema("step_timing", 1, {"step": "i64", "linearize_s": "f64", "solve_s": "f64", "step_s": "f64"})
# One row per (dataset, model, horizon, state): open-loop prediction error on held-out logs (stage=offline).
PREDICTION_ERRORS = Schema("prediction_errors", 1, {"dataset": "str", "model": "str", "horizon": "i64", "state": "str",
                                                    "rmse": "f64", "normalised_rmse": "f64", "n": "i64"})


@dataclass(frozen=True)
class Artifact:
    """A table read back from disk, with its provenance document."""

    frame: pl.DataFrame
    meta: dict[str, Any]
    provenance: dict[str, Any]
    path: Path


def sha256_file(path: str | os.PathLike) -> str:
    """Hex SHA-256 of a file's bytes."""
    digest = hashlib.sha256()
    with open(path, "rb") as handle:
        for block in iter(lambda: handle.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def sha256_json(obj: Any) -> str:
    """Hex SHA-256 of the canonical JSON of ``obj`` (sorted keys, no whitespace)."""
    text = json.dumps(obj, sort_keys=True, separators=(",", ":"), default=_json_default)
    return hashlib.sha256(text.encode()).hexdigest()


def _json_default(obj: Any) -> Any:
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, (np.floating, np.integer, np.bool_)):
        return obj.item()
    if isinstance(obj, Path):
        return str(obj)
    raise TypeError(f"not JSON-serialisable: {type(obj).__name__}")


def array_column(values: np.ndarray) -> pl.Series:
    """A float64 numpy array of shape (rows, *shape) as a polars fixed-size Array series."""
    values = np.ascontiguousarray(values, dtype=np.float64)
    if values.ndim < 2:
        raise ValueError("array_column needs shape (rows, n) or (rows, n, m)")
    return pl.Series(values=values, dtype=pl.Array(pl.Float64, values.shape[1:]))


def to_numpy(frame: pl.DataFrame, column: str) -> np.ndarray:
    """An Array column back to a float64 numpy array of shape (rows, *shape)."""
    return frame[column].to_numpy().astype(np.float64, copy=False)


def transitions_frame(x: np.ndarray, u: np.ndarray, x_next: np.ndarray, source_row: np.ndarray) -> pl.DataFrame:
    """A TRANSITIONS table: one row per (x_t, u_t, x_{t+T}); ``source_row`` indexes the collected set."""
    return pl.DataFrame({
        "x": array_column(x), "u": array_column(u), "x_next": array_column(x_next),
        "source_row": pl.Series(np.asarray(source_row), dtype=pl.Int64),
    })


_TEMP = re.compile(r"\..+\.(?:(\d+)-[0-9a-f]{8}|[a-z0-9_]{8})\.tmp")  # ours; the second form: mkstemp's, before


def _temp_path(path: Path) -> Path:
    return path.parent / f".{path.name}.{os.getpid()}-{secrets.token_hex(4)}.tmp"


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def remove_stale_temps(folder: str | os.PathLike) -> list[Path]:
    """Remove the temporaries in ``folder`` whose writing process is gone; returns them."""
    folder, removed = Path(folder), []
    for entry in (folder.iterdir() if folder.is_dir() else ()):
        match = _TEMP.fullmatch(entry.name)
        if match is None or (match.group(1) is not None and _alive(int(match.group(1)))):
            continue
        if entry.is_dir() and not entry.is_symlink():
            shutil.rmtree(entry, ignore_errors=True)
        else:
            entry.unlink(missing_ok=True)
        removed.append(entry)
    return removed


def _prepare(path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    remove_stale_temps(path.parent)
    return _temp_path(path)


class _Staged:
    """The writes of one :func:`all_or_nothing` block: files written under a private folder of
    the system's temporary directory, each to be moved onto its destination at the end."""

    def __init__(self):
        self.root = Path(tempfile.mkdtemp(prefix="diffgp-stage-"))
        self.files: dict[Path, Path] = {}  # destination -> staged file (a later write replaces)

    def write(self, path: Path, write: Any) -> None:
        staged = self.root / str(len(self.files)) / path.name
        staged.parent.mkdir()
        write(staged)
        self.files[path.absolute()] = staged

    def commit(self) -> None:
        for path, staged in self.files.items():
            _write_in_place(path, lambda tmp, staged=staged: shutil.copyfile(staged, tmp))


_STAGED: list[_Staged] = []  # the active all_or_nothing block, if any


@contextlib.contextmanager
def all_or_nothing():
    """Within the block, :func:`write_atomic` (and the writers built on it) stage each file; when
    the block ends without an exception every staged file is moved onto its path, one atomic
    rename each; on an exception none is, and no file or folder was created at a destination.

    A stage runs in one such block (stages.run_stage): a stage that fails on its third dataset
    leaves the first two's outputs as they were. Reading a file written earlier in the same
    block sees the old contents (no stage does). A block inside another joins it."""
    if _STAGED:
        yield
        return
    staged = _Staged()
    _STAGED.append(staged)
    try:
        try:
            yield
        finally:
            _STAGED.pop()  # before the commit: its writes are the real ones
        staged.commit()
    finally:
        shutil.rmtree(staged.root, ignore_errors=True)


def write_atomic(path: str | os.PathLike, write: Any) -> None:
    """Call ``write(tmp_path)`` then rename onto ``path``; never leaves a partial file. Inside
    :func:`all_or_nothing`, the rename waits for the block's end."""
    path = Path(path)
    if _STAGED:
        _STAGED[-1].write(path, write)
    else:
        _write_in_place(path, write)


def _write_in_place(path: Path, write: Any) -> None:
    """``write(tmp)`` beside ``path``, fsync, rename onto ``path``; the temporary goes on failure."""
    tmp = _prepare(path)
    os.close(os.open(tmp, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o666))  # the umask applies
    try:
        write(tmp)
        with open(tmp, "rb") as stream:
            os.fsync(stream.fileno())
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def write_dir_atomic(path: str | os.PathLike, write: Any, replace: bool = False) -> None:
    """Call ``write(tmp_dir)`` (a directory named like ``path`` that it creates) then move it to
    ``path``; an existing ``path`` is replaced only if ``replace`` (else FileExistsError)."""
    path = Path(path)
    tmp = _prepare(path)
    os.mkdir(tmp, 0o777)
    old = None
    try:
        write(tmp / path.name)
        if path.exists():
            if not replace:
                raise FileExistsError(f"{path}: exists")
            old = _temp_path(path)
            path.rename(old)
        try:
            (tmp / path.name).rename(path)
        except BaseException:
            if old is not None:
                old.rename(path)
                old = None
            raise
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)


def write_bytes_atomic(path: str | os.PathLike, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically."""
    write_atomic(path, lambda tmp: tmp.write_bytes(data))


def write_json_atomic(path: str | os.PathLike, obj: Any) -> None:
    """Write ``obj`` as indented, key-sorted JSON, atomically."""
    text = json.dumps(obj, indent=2, sort_keys=True, default=_json_default) + "\n"
    write_bytes_atomic(path, text.encode())


def write_artifact(
    path: str | os.PathLike,
    frame: pl.DataFrame,
    schema: Schema,
    *,
    config: Any,
    inputs: Iterable[str | os.PathLike] = (),
    meta: Mapping[str, Any] | None = None,
) -> Path:
    """Check ``frame`` against ``schema`` and write it with its provenance, atomically.

    ``config`` is the (JSON-able) config subtree the stage read; ``inputs`` the files it read.
    """
    path = Path(path)
    schema.check(frame, str(path))
    provenance = {
        "schema": schema.name,
        "version": schema.version,
        "config_hash": sha256_json(config),
        "inputs": {Path(p).as_posix(): sha256_file(p) for p in sorted(map(str, inputs))},
        "meta": dict(meta or {}),
    }
    table = frame.to_arrow()
    metadata = dict(table.schema.metadata or {})
    metadata[METADATA_KEY] = json.dumps(provenance, sort_keys=True, default=_json_default).encode()
    table = table.replace_schema_metadata(metadata)
    write_atomic(path, lambda tmp: pq.write_table(table, tmp, compression="zstd"))
    return path


def check_widths(art: Artifact, widths: Mapping[str, int], owner: str) -> Artifact:
    """Raise ArtifactError naming the file where an array column's width is not ``widths[column]``
    (``owner`` says whose width it is: an artifact of another system's layout)."""
    for column, width in widths.items():
        dtype = art.frame.schema[column]
        found = dtype.shape[0] if isinstance(dtype, pl.Array) else None
        if found != width:
            raise ArtifactError(f"{art.path}: column '{column}' holds {found} values per row, {owner} has "
                                f"{width} (an artifact of another system?)")
    return art


def _provenance(path: Path, metadata, schema: Schema) -> dict:
    """The diffgp provenance of ``path`` from its Parquet key-value metadata, checked to carry ``schema``."""
    raw = (metadata or {}).get(METADATA_KEY)
    if raw is None:
        raise ArtifactError(f"{path}: no diffgp provenance metadata; not a pipeline artifact")
    try:
        provenance = json.loads(raw)
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise ArtifactError(f"{path}: malformed diffgp provenance metadata (not JSON: {exc})") from None
    if not isinstance(provenance, dict) or not isinstance(provenance.get("meta", {}), dict):
        raise ArtifactError(f"{path}: malformed diffgp provenance metadata (expected a JSON object with a "
                            "'meta' object)")
    found = (provenance.get("schema"), provenance.get("version"))
    if found != (schema.name, schema.version):
        raise ArtifactError(
            f"{path}: expected schema '{schema.name}' v{schema.version}, found '{found[0]}' v{found[1]}"
        )
    return provenance


def _parquet(path: Path, read):
    """``read(path)`` (a pyarrow reader) on an existing, readable Parquet file, or an ArtifactError."""
    if not path.is_file():
        raise ArtifactError(f"{path}: artifact not found (run the stage that writes it first)")
    try:
        return read(path)
    except Exception as exc:  # pyarrow raises several types for corrupt files
        raise ArtifactError(f"{path}: not a readable Parquet file ({exc})") from None


def read_meta(path: str | os.PathLike, schema: Schema) -> dict:
    """The ``meta`` of an artifact carrying ``schema``, from its Parquet footer alone: no table is
    read and polars is not touched (a process about to fork workers must not start polars'
    thread pool: the forked children would wait on it forever)."""
    path = Path(path)
    return _provenance(path, _parquet(path, pq.read_schema).metadata, schema).get("meta", {})


def read_artifact(path: str | os.PathLike, schema: Schema) -> Artifact:
    """Read an artifact, checking that it exists, parses, and carries ``schema``."""
    path = Path(path)
    table = _parquet(path, pq.read_table)
    provenance = _provenance(path, table.schema.metadata, schema)
    frame = pl.from_arrow(table)
    schema.check(frame, str(path))
    return Artifact(frame=frame, meta=provenance.get("meta", {}), provenance=provenance, path=path)
