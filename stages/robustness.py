"""robustness: pushes under an unmodelled swinging weight, GP-MPC against the nominal MPC.

The test plant is the twin carrying ``system.robustness``'s payload (a swinging weight) instead
of the one it logged with. Each controller holds the robot at ``closed_loop.x0`` while it is
pushed at ``push_times``; a push counts as survived when the run reaches the next push (or the
end) without a fall. Writes one ``closed_loop`` rollout per controller at ``push_impulse`` and a
``push_sweep`` table over ``impulse_sweep``.
"""

from __future__ import annotations

import numpy as np
import polars as pl

from pipeline import artifacts
from pipeline.closed_loop import run_closed_loop
from pipeline.errors import ConfigError
from pipeline.tasks import GoalSequence, PushSchedule
from stages import common
from stages.evaluate import rollout_frame


def push_run(cfg, name: str, impulse: float):
    """One pushed hold; returns (rollout, pushes applied, pushes survived)."""
    rb, task = cfg.system.robustness, cfg.system.closed_loop
    period = common.dataset_config(cfg, rb.dataset).period
    system = common.system_model(cfg)
    names = list(system.state_names)
    hold = GoalSequence([[task.x0[names.index("X")], task.x0[names.index("Y")]]], 0.0, task.target,
                        pitch_index=names.index("psi"), pitch_limit=task.fall_pitch_limit)
    pushes = PushSchedule(rb.push_times, impulse, rb.push_duration)
    payload = {"payload_mass": rb.payload_mass, "payload_offset": tuple(rb.payload_offset),
               "payload_swing": rb.payload_swing, "payload_arm": rb.payload_arm}
    with common.make_plant(cfg, payload=payload) as plant:
        dynamics = common.dynamics_for(cfg, name, common.fitted(cfg, rb.dataset), period, "robustness.models")
        roll = run_closed_loop(plant, common.make_controller(cfg, dynamics), np.asarray(task.x0, dtype=np.float64), period,
                               int(round(rb.duration_s / period)), task=hold, events=pushes)
    return roll, pushes, pushes.survived(roll.fell, len(roll.t) * period)


def input_asymmetry(roll, pushes: PushSchedule, window: float, torque_constant: float) -> float:
    """Mean |T_l − T_r| [N·m] (T = K·u) over the ``window`` seconds after each applied push."""
    mask = np.zeros(len(roll.t), dtype=bool)
    for t_push in pushes.applied:
        mask |= (roll.t >= t_push) & (roll.t < t_push + window)
    if not mask.any():
        return float("nan")
    return float(np.mean(np.abs(roll.u[mask, 0] - roll.u[mask, 1])) * torque_constant)


def run(cfg) -> None:
    common.pin_threads(cfg.model.threads)
    rb = cfg.system.robustness
    if rb is None:
        raise ConfigError(f"system '{cfg.system.name}' defines no robustness experiment (system.robustness)")
    K = float(cfg.system.params.K)
    out = common.stage_dir(cfg, "robustness")
    read = {"robustness": common.plain(rb), "task": common.plain(cfg.system.closed_loop),
            "mpc": common.plain(cfg.mpc), "twin": common.plain(cfg.system.twin)}
    model_path = common.fitted(cfg, rb.dataset)
    models = [str(m).lower() for m in rb.models]
    for name in models:
        roll, pushes, survived = push_run(cfg, name, rb.push_impulse)
        meta = {"model": name, "impulse": rb.push_impulse, "pushes": len(rb.push_times),
                "pushes_applied": len(pushes.applied), "pushes_survived": survived,
                "fell": roll.fell, "stop_reason": roll.stop_reason,
                "input_asymmetry_Nm": input_asymmetry(roll, pushes, rb.recovery_window_s, K),
                "push_times": pushes.applied, "period": common.dataset_config(cfg, rb.dataset).period,
                "state_names": list(common.system_model(cfg).state_names),
                "input_names": list(common.system_model(cfg).input_names)}
        artifacts.write_artifact(out / f"{name}.parquet", rollout_frame(roll), artifacts.CLOSED_LOOP,
                                 config={**read, "model": name}, inputs=[model_path] if name == "gp" else [],
                                 meta=meta)
        print(f"robustness: {name}: survived {survived}/{len(rb.push_times)} pushes of {rb.push_impulse} N*s, "
              f"fell={roll.fell}, |T_l - T_r| {meta['input_asymmetry_Nm']:.3f} N*m")
    rows = []
    for impulse in rb.impulse_sweep:
        for name in models:
            roll, pushes, survived = push_run(cfg, name, impulse)
            rows.append({"impulse": float(impulse), "model": name, "pushes": len(rb.push_times),
                         "pushes_survived": survived, "fell": roll.fell})
            print(f"robustness: sweep {impulse} N*s {name}: {survived}/{len(rb.push_times)}")
    frame = pl.DataFrame(rows, schema={"impulse": pl.Float64, "model": pl.String, "pushes": pl.Int64,
                                       "pushes_survived": pl.Int64, "fell": pl.Boolean})
    artifacts.write_artifact(out / "sweep.parquet", frame, artifacts.PUSH_SWEEP, config=read,
                             inputs=[model_path], meta={"models": models})
