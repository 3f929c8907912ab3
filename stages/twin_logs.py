"""twin_logs: record robot-style logs from the simulated twin (kept apart from ingesting them).

The nominal-model MPC drives ``system.twin.log_goals`` (cycled) on the twin plant (payload,
actuation delay, sensor noise from ``system.twin``) with Gaussian input noise for exploration.
Logged: the measured (noisy) state at every control instant t_k on ``/segway/state`` (CSV:
the state columns), the command computed from it stamped t_k + command_latency on
``/segway/cmd`` (CSV: the input columns). Writes every path in ``system.twin.outputs``:
``.csv`` (wide; empty cells where a signal has no sample), ``.mcap`` (JSON messages) or a
ROS 2 bag directory (any other name). Each log's metadata says it comes from a simulation.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from pipeline.artifacts import write_bytes_atomic
from pipeline.closed_loop import run_closed_loop
from pipeline.errors import ConfigError, PipelineError
from pipeline.logs.writers import write_csv, write_mcap_json, write_rosbag2
from pipeline.sampling import dataset_rng
from pipeline.tasks import GoalSequence
from stages import common


def run(cfg) -> None:
    twin, task = cfg.system.twin, cfg.system.closed_loop
    if twin is None or not twin.outputs or not twin.log_goals:
        raise ConfigError(f"system '{cfg.system.name}' needs system.twin.outputs and system.twin.log_goals")
    system = common.system_model(cfg)
    period = next(cfg.system.datasets[n].period for n in cfg.system.datasets)
    steps = int(round(twin.log_duration_s / period))
    controller = common.make_controller(cfg, common.analytic_dynamics(cfg, period))
    rng = dataset_rng(cfg.seed, "twin_exploration")
    std = np.asarray(twin.exploration_std or [0.0] * system.nu, dtype=np.float64)
    with common.make_plant(cfg) as plant:
        goals = GoalSequence(common.plain(twin.log_goals), task.goal_radius, task.target, position_index=(0, 1),
                             pitch_index=list(system.state_names).index("psi"), pitch_limit=task.fall_pitch_limit,
                             cycle=True, lookahead=task.goal_lookahead)
        roll = run_closed_loop(plant, controller, np.asarray(task.x0, dtype=np.float64), period, steps, task=goals,
                               input_noise=(lambda: rng.normal(0.0, std)) if np.any(std > 0) else None)
    if roll.fell:
        raise PipelineError(f"twin_logs: the nominal MPC fell after {len(roll.t)} steps; retune system.twin")
    t_state = np.append(roll.t, roll.t[-1] + period)
    states = np.vstack([roll.x, roll.x_next[-1:]])
    t_cmd = roll.t + twin.command_latency_s
    meta = {"source": "simulated twin (PyBullet), not a real robot",
            "system": cfg.system.name, "twin": json.dumps(common.plain(twin), sort_keys=True),
            "state_names": ",".join(system.state_names), "input_names": ",".join(system.input_names),
            "units": "X,Y m; theta,psi rad; v m/s; theta_dot,psi_dot rad/s; u wheel command (torque K*u N*m)",
            "rate_hz": str(1.0 / period), "seed": str(cfg.seed)}
    for out in (Path(p) for p in twin.outputs):
        if out.suffix == ".csv":
            t = np.concatenate([t_state, t_cmd])
            order = np.argsort(t, kind="stable")
            cols = {}
            for i, n in enumerate(system.state_names):
                cols[n] = np.concatenate([states[:, i], np.full(len(t_cmd), np.nan)])[order]
            for i, n in enumerate(system.input_names):
                cols[n] = np.concatenate([np.full(len(t_state), np.nan), roll.u[:, i]])[order]
            write_csv(out, t[order], cols)
            write_bytes_atomic(out.with_suffix(".meta.json"), (json.dumps(meta, indent=2, sort_keys=True) + "\n").encode())
        elif out.suffix == ".mcap":
            write_mcap_json(out, t_state, states, t_cmd, roll.u, meta)
        else:
            write_rosbag2(out, t_state, states, t_cmd, roll.u, meta)
        print(f"twin_logs: {len(t_state)} states, {len(t_cmd)} commands -> {out}")
    print(f"twin_logs: the nominal MPC reached {roll.goals_total_reached} goals in {len(roll.t) * period:.0f} s")
