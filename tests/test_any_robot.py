"""Bring your own robot: a system is its own files plus configs, under any name, with or without
a model or a simulator.

- a copy of a shipped system config under a new name composes and picks its own MPC tuning;
- a robot known only from its logs (no model, no plant) is ingested, fitted and reported by the
  real CLI, and its report says where the data came from without any twin text;
- the cart-pole, the third system, is named only in its own files (a new system touches no
  shared code).
"""

from __future__ import annotations

import json
import re
import subprocess
from pathlib import Path

import numpy as np
import pytest
import yaml

from conftest import ROOT, compose_config, run_cli

CONF = ROOT / "conf"


def _searchpath(conf: Path) -> str:
    return f"hydra.searchpath=[file://{conf}]"


def test_a_copied_system_config_composes_under_its_new_name(tmp_path):
    """conf/system/segway_hw.yaml copied to myrobot.yaml: the MPC is segway_hw's, not mpc/myrobot."""
    conf = tmp_path / "conf" / "system"
    conf.mkdir(parents=True)
    text = (CONF / "system" / "segway_hw.yaml").read_text().replace("name: segway_hw", "name: myrobot")
    (conf / "myrobot.yaml").write_text(text)
    with compose_config(["system=myrobot", _searchpath(tmp_path / "conf")]) as cfg:
        assert cfg.system.name == "myrobot"
        mine = {k: v for k, v in cfg.mpc.items()}
    with compose_config(["system=segway_hw"]) as cfg:
        assert mine == {k: v for k, v in cfg.mpc.items()}
    with compose_config(["system=myrobot", "mpc=pendulum", _searchpath(tmp_path / "conf")]) as cfg:
        assert cfg.mpc.horizon == 30  # mpc=<name> still picks another tuning


LOGS_ONLY = """
defaults:
  - /mpc@_global_.mpc: segway_hw
  - _self_
name: logbot
model: null          # no nominal model
plant: null          # no simulator: learn from the logs alone
states: [X, Y, theta, v, theta_dot, psi, psi_dot]
inputs: [u_left, u_right]
angle_states: [theta]
logs:
  files: [{log}]
  time_column: t
  signals:
    X: {{column: X}}
    Y: {{column: Y}}
    theta: {{column: theta}}
    v: {{column: v}}
    theta_dot: {{column: theta_dot}}
    psi: {{column: psi}}
    psi_dot: {{column: psi_dot}}
    u_left: {{column: u_left}}
    u_right: {{column: u_right}}
  command_latency_s: 0.01
datasets:
  drive:
    n: 100000
    period: 0.05
    method: logs
    gp_inputs: [theta, v, theta_dot, psi, psi_dot, u_left, u_right]
    gp_outputs: [theta, v, theta_dot, psi, psi_dot]
    cluster: agglomerative
    n_clusters: 30
"""


def test_a_logs_only_robot_runs_ingest_to_report(tmp_path):
    conf = tmp_path / "conf" / "system"
    conf.mkdir(parents=True)
    log = tmp_path / "my_robot_drive.csv"  # a user's CSV log (the bytes of the twin's, under the user's name)
    log.write_bytes((ROOT / "data" / "segway_hw" / "logs" / "twin.csv").read_bytes())
    before = log.read_bytes()
    (conf / "logbot.yaml").write_text(LOGS_ONLY.format(log=log))
    common = ["system=logbot", _searchpath(tmp_path / "conf"), f"paths.data={tmp_path}/data",
              f"paths.reports={tmp_path}/reports", "model.restarts=1", "model.max_iter=40", "report.rerun=false"]
    for stage in ("ingest", "cluster", "fit", "report"):
        run_cli(f"stage={stage}", *common, check=True)
    report = (tmp_path / "reports" / "logbot" / "report.md").read_text()
    metrics = json.loads((tmp_path / "reports" / "logbot" / "metrics.json").read_text())
    assert metrics["datasets"]["drive"]["n_train"] == 30
    assert metrics["datasets"]["drive"]["n_transitions"] > 1000
    assert f"ingested from the logs ['{log.as_posix()}']" in report
    assert "twin" not in report.lower() and "closed loop" not in report.lower()
    assert log.read_bytes() == before  # the user's log is only read
    # a stage that needs what the robot lacks says so in one line
    proc = run_cli("stage=collect", *common)
    assert proc.returncode == 2
    assert proc.stderr.strip().splitlines() == [proc.stderr.strip()]
    assert "no plant (system.plant is null)" in proc.stderr


NEW_SYSTEM = "cartpole"
OWN_FILES = {  # what adding the cart-pole touched: its own files, its DAG stages, docs, its outputs
    "conf/system/cartpole.yaml", "conf/mpc/cartpole.yaml", "pipeline/systems/cartpole.py",
    "pipeline/plants/pybullet_cartpole.py", "tests/test_cartpole.py", "tests/test_any_robot.py",
    "dvc.yaml", "dvc.lock", "README.md",
}


def test_the_third_system_touches_only_its_own_files():
    tracked = subprocess.run(["git", "ls-files"], cwd=ROOT, capture_output=True, text=True, check=True).stdout
    mentions = set()
    for name in tracked.split():
        path = ROOT / name
        generated = name.startswith(f"reports/{NEW_SYSTEM}/") or name in ("reports/index.html", "reports/index.md")
        if generated or not path.is_file() or path.suffix in {".png", ".parquet"}:  # (index.*: every report, by stage=site)
            continue
        if re.search(NEW_SYSTEM, path.read_text(errors="ignore"), flags=re.IGNORECASE):
            mentions.add(name)
    assert "pipeline/systems/cartpole.py" in mentions  # the search sees the system's own files
    assert mentions <= OWN_FILES, f"shared files name the cart-pole: {sorted(mentions - OWN_FILES)}"
    config = yaml.safe_load((CONF / "system" / "cartpole.yaml").read_text())
    assert config["model"].startswith("pipeline.systems.cartpole.") and config["plant"].startswith(
        "pipeline.plants.pybullet_cartpole.")


PLUGIN = ["stage=evaluate", "system=pendulum", "system.closed_loop.models=[true]", "report.rerun=false",
          "system.closed_loop.kind=plugin_tasks.Settle", "system.closed_loop.duration_s=6.0"]


def test_a_task_of_ones_own_runs_through_the_evaluate_stage(tmp_path):
    """closed_loop.kind names a Task subclass: it is built with target and task_args, its
    reference drives the MPC, the run stops once it is finished, and its outcome is the meta."""
    from conftest import run_main

    from pipeline.records import Rollout

    result = run_main(*PLUGIN, f"paths.data={tmp_path}", "+system.closed_loop.task_args.radius=0.1",
                      "+system.closed_loop.task_args.steps=4")
    assert result.code == 0, result.stderr
    roll = Rollout.read(tmp_path / "pendulum" / "evaluate" / "true.parquet")
    assert roll.meta["success"] is True and roll.meta["settle_steps"] == 4
    assert roll.stop_reason == "task finished" and roll.meta["fell"] is False
    # it stopped at the fourth consecutive measurement near the upright (the last, not applied)
    measured = np.vstack([roll.x, roll.x_next[-1:]])
    near = np.abs((measured[:, 0] + np.pi) % (2 * np.pi) - np.pi) < 0.1
    first = next(k for k in range(len(near) - 3) if near[k:k + 4].all())
    assert first + 4 == len(measured) and first > 10  # a swing-up, then four steps near the top
    assert roll.meta["time_to_target_s"] == pytest.approx((first + 3) * 0.05)


@pytest.mark.parametrize(("overrides", "message"), [
    (["system.closed_loop.kind=plugin_tasks.Missing", "+system.closed_loop.task_args.radius=0.1"],
     "system.closed_loop.kind: module 'plugin_tasks' has no 'Missing'"),
    (["system.closed_loop.kind=plugin_tasks.Settle"], "system.closed_loop.task_args: plugin_tasks.Settle does not take"),
    (["system.closed_loop.kind=plugin_tasks.Settle", "+system.closed_loop.task_args.radius=-1"],
     "system.closed_loop.task_args: plugin_tasks.Settle rejected its arguments: radius must be positive"),
    (["system.closed_loop.kind=plugin_tasks.Broken", "+system.closed_loop.task_args.radius=0.1"],
     "plugin_tasks.Broken.outcome returned {'success': 'yes'}"),
    (["system.closed_loop.kind=plugin_tasks.NoOutcome", "+system.closed_loop.task_args.radius=0.1"],
     "plugin_tasks.NoOutcome does not implement outcome"),
    (["system.closed_loop.kind=circle"], r"system.closed_loop.kind: .circle. is neither hold \| goals"),
    (["system.closed_loop.kind=hold", "+system.closed_loop.task_args.radius=0.1"],
     "system.closed_loop.task_args: \\['radius'\\]: kind hold takes none"),
])
def test_a_task_plugin_that_cannot_run_is_one_error_line(tmp_path, overrides, message):
    import re

    from conftest import assert_one_error_line, run_main

    args = [a for a in PLUGIN if not a.startswith("system.closed_loop.kind=")]
    result = run_main(*args, f"paths.data={tmp_path}", *overrides)
    assert result.code != 0
    line = assert_one_error_line(result.stderr)
    assert re.search(message, line), line
    assert not (tmp_path / "pendulum" / "evaluate" / "true.parquet").exists()
