"""twin_logs: record robot-style logs from the simulated twin (kept apart from ingesting them).

The nominal-model MPC drives ``system.twin.log_goals`` (cycled) on the system's plant (with its
``plant_args``: payload, actuation delay; and its ``sensor_noise_std``) with Gaussian input noise
for exploration.
Logged: the measured (noisy) state at every control instant t_k on ``/segway/state`` (CSV:
the state columns), the command computed from it stamped t_k + command_latency on
``/segway/cmd`` (CSV: the input columns). Writes every path of ``system.twin.outputs`` under
``<paths.data>/<system>/logs/``: ``.csv`` (wide; empty cells where a signal has no sample),
``.mcap`` (JSON messages) or a ROS 2 bag directory (any other name). Each log's metadata says it
comes from a simulation; a target that holds anything else (a user's log, a folder with other
files) is refused before the simulation starts, and nothing is deleted.
"""

from __future__ import annotations

import json
import logging

import numpy as np

from pipeline.errors import ConfigError, PipelineError
from pipeline.logs.writers import may_overwrite, write_csv, write_mcap_json, write_rosbag2
from pipeline.sampling import dataset_rng
from stages import factories

log = logging.getLogger(__name__)


def run(cfg) -> None:
    twin = cfg.system.twin
    if twin is None or not twin.outputs or not twin.log_goals:
        raise ConfigError(f"system '{cfg.system.name}' needs system.twin.outputs and system.twin.log_goals")
    outputs = [factories.catalog(cfg).logs_dir() / p for p in twin.outputs]
    for out in outputs:
        if not may_overwrite(out):
            raise PipelineError(f"{out}: exists and is not a log twin_logs wrote; move it away or choose "
                                "another system.twin.outputs (nothing was written)")
    system = factories.coordinates(cfg)
    period = next(cfg.system.datasets[n].period for n in cfg.system.datasets)
    steps = int(round(twin.log_duration_s / period))
    rng = dataset_rng(cfg.seed, "twin_exploration")
    with factories.make_plant(cfg) as plant:
        roll = factories.record_nominal_mpc(cfg, plant, period, steps,
                                            factories.make_task(cfg, cycle=True, goals=twin.log_goals),
                                            twin.exploration_std, rng, "twin_logs", "retune system.twin")
    t_state = np.append(roll.t, roll.t[-1] + period)
    states = np.vstack([roll.x, roll.x_next[-1:]])
    t_cmd = roll.t + twin.command_latency_s
    described = {**factories.plain(cfg.system.plant_args), "noise_std": factories.plain(cfg.system.sensor_noise_std),
                 **factories.plain(twin), "outputs": [out.as_posix() for out in outputs]}
    meta = {"source": "simulated twin (PyBullet), not a real robot",
            "system": cfg.system.name, "twin": json.dumps(described, sort_keys=True),
            "state_names": ",".join(system.state_names), "input_names": ",".join(system.input_names),
            "units": "X,Y m; theta,psi rad; v m/s; theta_dot,psi_dot rad/s; u wheel command (torque K*u N*m)",
            "rate_hz": str(1.0 / period), "seed": str(cfg.seed)}
    for out in outputs:
        if out.suffix.lower() == ".csv":
            t = np.concatenate([t_state, t_cmd])
            order = np.argsort(t, kind="stable")
            cols = {}
            for i, n in enumerate(system.state_names):
                cols[n] = np.concatenate([states[:, i], np.full(len(t_cmd), np.nan)])[order]
            for i, n in enumerate(system.input_names):
                cols[n] = np.concatenate([np.full(len(t_state), np.nan), roll.u[:, i]])[order]
            write_csv(out, t[order], cols, meta)
        elif out.suffix.lower() == ".mcap":
            write_mcap_json(out, t_state, states, t_cmd, roll.u, meta)
        else:
            write_rosbag2(out, t_state, states, t_cmd, roll.u, meta)
        log.info(f"twin_logs: {len(t_state)} states, {len(t_cmd)} commands -> {out}")
    log.info(f"twin_logs: the nominal MPC reached {roll.goals_total_reached} goals in {len(roll.t) * period:.0f} s")
