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
