"""stage=offline: open-loop prediction errors on held-out logs (pipeline/prediction.py).

1. The metric against hand computations: windows inside one segment only, an explicit rollout
   loop, H = 1 as the one-step error, the "no change" guess's closed form sqrt(1 + d̄²/σ²),
   angles wrapped, σ = 0 as NaN, an exactly affine system scored ~0 by the affine fit.
2. The config's range checks name their key; segway_hw's shipped held-out log (a twin log of
   another seed and other goals) resamples under its logs config.
3. The stage through the CLI on a pendulum known from its logs (model set, then null): the
   record has one row per (model, horizon, state), the nominal model that generated the logs
   scores ~0 at every horizon (so no window crosses a split gap or a file boundary), the window
   counts are the hand counts; a bad held-out log is one error line and nothing is written.
   The report section reads the record back.
"""

from __future__ import annotations

import json
import math
import shutil

import numpy as np
import polars as pl
import pytest
from omegaconf import OmegaConf

from conftest import PARAMS, ROOT, assert_one_error_line, compose_config, pendulum, run_cli, run_main, tree

from pipeline import artifacts
from pipeline.config import check
from pipeline.dynamics import AffineDynamics
from pipeline.errors import ConfigError
from pipeline.linear_model import fit_affine
from pipeline.logs.transitions import transitions_from_logs
from pipeline.logs.writers import write_csv
from pipeline.prediction import horizon_errors, window_starts
from pipeline.records import GPModel, PredictionErrors
from pipeline.systems.base import wrap_angle
from stages import factories


class Linear:
    """x⁺ = M x + N u + c: a model with a known rollout."""

    def __init__(self, M, N, c):
        self.M, self.N, self.c = np.asarray(M), np.asarray(N), np.asarray(c)

    def predict(self, x, u):
        return np.atleast_2d(x) @ self.M.T + np.atleast_2d(u) @ self.N.T + self.c


def _trajectory(model, x0, u):
    """States x_0 … x_n of ``model`` from x0 under inputs u (n, nu): (n + 1, nx)."""
    xs = [np.asarray(x0, dtype=np.float64)]
    for u_k in u:
        xs.append(model.predict(xs[-1], u_k)[0])
    return np.array(xs)


def _segments(parts):
    """Concatenated transitions of trajectories ``parts`` [(states (m+1, nx), u (m, nu))] and their labels."""
    x = np.concatenate([s[:-1] for s, _ in parts])
    x_next = np.concatenate([s[1:] for s, _ in parts])
    u = np.concatenate([u for _, u in parts])
    segment = np.concatenate([np.full(len(u), i) for i, (_, u) in enumerate(parts)])
    return x, u, x_next, segment


M = np.array([[1.0, 0.05], [-0.2, 0.97]])
N = np.array([[0.0], [0.1]])
C = np.array([0.01, -0.02])
TRUE = Linear(M, N, C)


def _logged(rng, lengths=(12, 9)):
    """Transitions of TRUE (slightly noisy) in segments of ``lengths``, each from its own start."""
    parts = []
    for m in lengths:
        u = rng.uniform(-1, 1, (m, 1))
        states = _trajectory(TRUE, rng.uniform(-1, 1, 2), u) + 1e-3 * rng.standard_normal((m + 1, 2))
        parts.append((states, u))
    return _segments(parts)


# --- 1. the metric ------------------------------------------------------------------------------
def test_windows_stay_inside_one_segment():
    seg = np.array([0, 0, 0, 1, 1, 2, 2, 2, 2])
    assert window_starts(seg, 1).tolist() == list(range(9))
    assert window_starts(seg, 2).tolist() == [0, 1, 3, 5, 6, 7]
    assert window_starts(seg, 3).tolist() == [0, 5, 6]
    assert window_starts(seg, 4).tolist() == [5]
    assert window_starts(seg, 5).tolist() == []
    # a label that comes back later is another run
    assert window_starts(np.array([0, 0, 1, 0, 0]), 2).tolist() == [0, 3]


def test_h_step_error_is_the_hand_rollout():
    rng = np.random.default_rng(0)
    x, u, x_next, segment = _logged(rng)
    model = Linear(M * 1.02, N * 0.9, C + 0.005)  # a slightly wrong model
    for H in (1, 3, 7):
        errors, changes = [], []
        for k in range(len(x)):
            if k + H > len(x) or len(set(segment[k:k + H])) != 1:
                continue
            xh = x[k]
            for j in range(H):
                xh = model.predict(xh, u[k + j])[0]
            errors.append(xh - x_next[k + H - 1])
            changes.append(x_next[k + H - 1] - x[k])
        errors, changes = np.array(errors), np.array(changes)
        got = horizon_errors(model, x, u, x_next, segment, H)
        assert got.n == len(errors) == sum(max(m - H + 1, 0) for m in (12, 9))
        rmse = np.sqrt((errors**2).mean(0))
        sigma = np.sqrt(((changes - changes.mean(0)) ** 2).mean(0))
        np.testing.assert_allclose(got.rmse, rmse, rtol=1e-12)
        np.testing.assert_allclose(got.change_std, sigma, rtol=1e-12)
        np.testing.assert_allclose(got.normalised, rmse / sigma, rtol=1e-12)


def test_one_step_error_is_the_prediction_error_of_every_transition():
    x, u, x_next, segment = _logged(np.random.default_rng(1))
    model = Linear(M * 0.98, N, C)
    got = horizon_errors(model, x, u, x_next, segment, 1)
    assert got.n == len(x)
    np.testing.assert_allclose(got.rmse, np.sqrt(((model.predict(x, u) - x_next) ** 2).mean(0)), rtol=1e-12)
    np.testing.assert_allclose(got.change_std, (x_next - x).std(0), rtol=1e-12)


def test_the_no_change_guess_scores_sqrt_one_plus_mean_over_std_squared():
    x, u, x_next, segment = _logged(np.random.default_rng(2), lengths=(30,))
    still = Linear(np.eye(2), np.zeros((2, 1)), np.zeros(2))
    for H in (1, 4):
        got = horizon_errors(still, x, u, x_next, segment, H)
        d = x_next[H - 1:] - x[: len(x) - H + 1]
        np.testing.assert_allclose(got.normalised, np.sqrt(1 + d.mean(0) ** 2 / d.var(0)), rtol=1e-12)


def test_an_exactly_affine_system_is_scored_zero_by_the_affine_fit_and_windows_never_cross_a_split():
    rng = np.random.default_rng(3)
    parts = []
    for m in (15, 15):  # the second segment starts far from where the first ended
        u = rng.uniform(-1, 1, (m, 1))
        parts.append((_trajectory(TRUE, rng.uniform(-1, 1, 2) + 5 * len(parts), u), u))
    x, u, x_next, segment = _segments(parts)
    s, y = np.concatenate([x, u], axis=1), x_next - x
    affine = AffineDynamics(fit_affine(s, y, 0.0), [0, 1, 2], nx=2, nu=1, period=0.05)
    for H in (1, 5, 15):
        got = horizon_errors(affine, x, u, x_next, segment, H)
        assert got.n == 2 * (15 - H + 1)
        assert np.all(got.rmse < 1e-9) and np.all(got.normalised < 1e-8)
    # the same data taken as one segment: windows across the jump are far off
    assert horizon_errors(affine, x, u, x_next, np.zeros_like(segment), 5).rmse.max() > 0.1


def test_angle_states_are_compared_wrapped():
    x, u, x_next, segment = _logged(np.random.default_rng(4), lengths=(20,))
    turned = Linear(M, N, C + np.array([2 * np.pi, 0.0]))  # TRUE, but a full turn further in state 0
    wrapped = horizon_errors(turned, x, u, x_next, segment, 1, angle_indices=[0])
    exact = horizon_errors(TRUE, x, u, x_next, segment, 1, angle_indices=[0])
    np.testing.assert_allclose(wrapped.rmse, exact.rmse, atol=1e-12)
    assert horizon_errors(turned, x, u, x_next, segment, 1).rmse[0] > 6
    big = x_next.copy()
    big[:, 0] += 2 * np.pi  # a logged change of a full turn is no change
    np.testing.assert_allclose(horizon_errors(TRUE, x, u, big, segment, 1, [0]).change_std[0],
                               wrap_angle(x_next[:, 0] - x[:, 0]).std(), rtol=1e-12)


def test_a_state_that_never_changes_has_no_normalised_error():
    x, u, x_next, segment = _logged(np.random.default_rng(5), lengths=(10,))
    x[:, 1] = x_next[:, 1] = 0.3
    got = horizon_errors(TRUE, x, u, x_next, segment, 1)
    assert math.isnan(got.normalised[1]) and math.isfinite(got.normalised[0])


# --- 2. config ----------------------------------------------------------------------------------
@pytest.mark.parametrize(("override", "key"), [
    ("system.offline.horizons=[1,0]", "system.offline.horizons[1]"),
    ("system.offline.horizons=[]", "system.offline.horizons"),
    ("system.offline.horizons=[5,5]", "system.offline.horizons"),
    ("system.offline.datasets=[nosuch]", "system.offline.datasets[0]"),
    ("system.offline.files=[]", "system.offline.files"),
])
def test_a_bad_offline_value_names_its_key(override, key):
    with compose_config(["stage=offline", "system=segway_hw", override]) as cfg:
        with pytest.raises(ConfigError) as err:
            check(cfg)
    assert str(err.value).startswith(f"{key}: "), err.value


def test_the_shipped_hardware_config_scores_its_held_out_log():
    with compose_config(["stage=offline", "system=segway_hw"]) as cfg:
        check(cfg)
        assert list(cfg.system.offline.files) == ["data/segway_hw/logs/heldout.csv"]
        assert list(cfg.system.offline.horizons) == [1, 5, 20]


def test_the_shipped_held_out_log_is_a_twin_log_apart_from_the_training_log():
    with compose_config(["stage=offline", "system=segway_hw"]) as cfg:
        logs, coords = OmegaConf.to_container(cfg.system.logs, resolve=True), factories.coordinates(cfg)
        files, period = list(cfg.system.offline.files), cfg.system.datasets.move_forward.period
        training_goals = OmegaConf.to_container(cfg.system.twin.log_goals)
    x, u, x_next, segment, summary = transitions_from_logs([ROOT / f for f in files], logs, coords, period)
    assert len(x) == 600 and summary["segments"] == 1 and not summary["warnings"]
    meta = json.loads((ROOT / "data" / "segway_hw" / "logs" / "heldout.meta.json").read_text())
    assert "simulated twin" in meta["source"] and meta["seed"] == "1"
    assert json.loads(meta["twin"])["log_goals"] != training_goals


# --- 3. the stage -------------------------------------------------------------------------------
T = 0.05
SYSTEM = """
defaults:
  - /mpc@_global_.mpc: pendulum
  - _self_
name: logpend
model: {model}
params: {{mass: {mass}, length: {length}, gravity: {gravity}}}
states: [theta, theta_dot]
inputs: [u]
angle_states: [theta]
plant: null
logs:
  files: [{train}]
  signals: {{theta: {{column: theta}}, theta_dot: {{column: theta_dot}}, u: {{column: u}}}}
datasets:
  swing:
    n: 100000
    period: {T}
    method: logs
    gp_inputs: [theta, theta_dot, u]
    cluster: agglomerative
    n_clusters: 40
offline:
  files: [{held_a}, {held_b}]
  horizons: [1, 3, 10]
"""
SEGMENTS = (40, 25, 30)  # held-out transitions: held_a splits into 40 and 25 at a gap, held_b has 30


def _pendulum_log(path, rng, runs):
    """A CSV of the RK4 pendulum (what SystemDynamics predicts with 5 substeps) at 20 Hz, θ logged
    wrapped; ``runs`` transitions per run, each run from its own state, 0.5 s of silence between."""
    ts, cols, t0 = [], {"theta": [], "theta_dot": [], "u": []}, 0.0
    for m in runs:
        u = rng.uniform(-0.6, 0.6, (m + 1, 1))
        x = [np.array([rng.uniform(2.0, 4.0), rng.uniform(-3, 3)])]
        for k in range(m):
            x.append(pendulum().step_numpy(x[-1][None], u[k][None], T, 5)[0])
        x = np.array(x)
        ts.append(t0 + T * np.arange(m + 1))
        cols["theta"].append(wrap_angle(x[:, 0]))
        cols["theta_dot"].append(x[:, 1])
        cols["u"].append(u[:, 0])
        t0 = ts[-1][-1] + 0.5 + T
    write_csv(path, np.concatenate(ts), {k: np.concatenate(v) for k, v in cols.items()})
    return path


@pytest.fixture(scope="module")
def fitted(tmp_path_factory):
    """A logs-only pendulum ingested, clustered and fitted in process; its config overrides."""
    root = tmp_path_factory.mktemp("offline")
    rng = np.random.default_rng(0)
    train = _pendulum_log(root / "train.csv", rng, [300])
    held_a = _pendulum_log(root / "held_a.csv", rng, SEGMENTS[:2])
    held_b = _pendulum_log(root / "held_b.csv", rng, SEGMENTS[2:])
    conf = root / "conf" / "system"
    conf.mkdir(parents=True)
    (conf / "logpend.yaml").write_text(SYSTEM.format(model="pipeline.systems.pendulum.Pendulum", T=T, train=train,
                                                     held_a=held_a, held_b=held_b, **PARAMS))
    common = ["system=logpend", f"hydra.searchpath=[file://{root / 'conf'}]", f"paths.data={root / 'data'}",
              f"paths.reports={root / 'reports'}", "model.restarts=1", "model.max_iter=40", "model.workers=1"]
    for stage in ("ingest", "cluster", "fit"):
        result = run_main(f"stage={stage}", *common)
        assert result.code == 0, result.stderr
    return root, common


@pytest.fixture(scope="module")
def scored(fitted):
    root, common = fitted
    proc = run_cli("stage=offline", *common, check=True)
    return root, common, proc, PredictionErrors.read(root / "data" / "logpend" / "offline" / "swing.parquet")


def test_the_stage_writes_one_row_per_model_horizon_and_state(scored):
    root, _, proc, record = scored
    frame = pl.DataFrame(record.rows)
    assert frame.height == 5 * 3 * 2
    assert frame["model"].unique(maintain_order=True).to_list() == ["gp", "gp_affine", "gp_select", "affine", "nominal"]
    chosen = GPModel.read(root / "data" / "logpend" / "fit" / "swing.gp_select.parquet").meta["selection"]["chosen"]
    errors = ["horizon", "state", "rmse", "normalised_rmse", "n"]
    assert (frame.filter(pl.col("model") == "gp_select").select(errors)
            .equals(frame.filter(pl.col("model") == chosen).select(errors)))  # a copy of the chosen record
    for H in (1, 3, 10):  # windows inside each of the three segments, none across a gap or a file
        n = frame.filter(pl.col("horizon") == H)["n"].unique().to_list()
        assert n == [sum(m - H + 1 for m in SEGMENTS)]
    nominal = frame.filter(pl.col("model") == "nominal")
    assert nominal["rmse"].max() < 1e-6  # the model that generated the logs
    gp = frame.filter((pl.col("model") == "gp") & (pl.col("horizon") == 1))
    assert gp["normalised_rmse"].max() < 0.5 and gp["rmse"].min() > 0
    assert record.meta["segments"] == 3 and record.meta["n_transitions"] == sum(SEGMENTS)
    assert record.meta["n_train"] == 40
    path = root / "data" / "logpend" / "offline" / "swing.parquet"
    inputs = set(artifacts.read_artifact(path, artifacts.PREDICTION_ERRORS).provenance["inputs"])
    assert inputs == {(root / n).as_posix() for n in ("held_a.csv", "held_b.csv")} | {
        (root / "data" / "logpend" / "fit" / n).as_posix()
        for n in ("swing.parquet", "swing.gp_affine.parquet", "swing.gp_select.parquet", "swing.affine.parquet")}
    assert "offline: swing: 95 held-out transitions in 3 segment(s)" in proc.stdout


def test_a_robot_without_a_model_gets_the_learned_models_rows_only(fitted, tmp_path):
    root, common = fitted
    data = tmp_path / "data"
    shutil.copytree(root / "data", data)
    result = run_main("stage=offline", *common, f"paths.data={data}", "system.model=null")
    assert result.code == 0, result.stderr
    record = PredictionErrors.read(data / "logpend" / "offline" / "swing.parquet")
    assert {r["model"] for r in record.rows} == {"gp", "gp_affine", "gp_select", "affine"}


def test_a_bad_held_out_log_is_one_error_line_and_nothing_is_written(fitted, tmp_path):
    root, common = fitted
    bad = tmp_path / "bad.csv"
    lines = (root / "held_b.csv").read_text().splitlines()
    assert lines[0] == "t,theta,theta_dot,u"
    cells = lines[7].split(",")
    cells[2] = "oops"  # text in theta_dot's column
    lines[7] = ",".join(cells)
    bad.write_text("\n".join(lines) + "\n")
    before = tree(root / "data")
    result = run_main("stage=offline", *common, f"system.offline.files=[{root / 'held_a.csv'},{bad}]")
    assert result.code == 2
    line = assert_one_error_line(result.stderr)
    assert str(bad) in line and "row" in line
    assert tree(root / "data") == before


def test_the_report_section_tables_and_plots_the_record(scored, tmp_path):
    from stages.report_offline import section

    root, common, _, _ = scored
    with compose_config(common) as cfg:
        metrics, lines = section(cfg, tmp_path, 60)
    assert (tmp_path / "offline_swing.png").stat().st_size > 0
    m = metrics["swing"]
    assert set(m["mean_normalised_rmse"]) == {"gp", "gp_affine", "gp_select", "affine", "nominal"}
    assert m["windows"] == {f"H{h}": sum(s - h + 1 for s in SEGMENTS) for h in (1, 3, 10)}
    assert m["mean_normalised_rmse"]["nominal"]["H10"] < 1e-5
    table = [ln for ln in lines if ln.startswith("| nominal |")]
    assert len(table) == 3 and all("**" in ln for ln in table)  # the exact model is the best everywhere
