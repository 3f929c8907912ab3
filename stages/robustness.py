"""robustness: pushes under an unmodelled swinging weight, GP-MPC against the nominal MPC.

The test plant is ``system.plant`` with ``system.robustness.plant_args`` replacing some of its own
(for the segway twin: a swinging weight instead of the fixed one it logged with). Each controller holds the robot at ``closed_loop.x0`` while it is
pushed at ``push_times``; a push counts as survived when the run reaches the next push (or the
end) without a fall. Writes one ``closed_loop`` rollout per controller at ``push_impulse`` and a
``push_sweep`` table over ``impulse_sweep``.
"""

from __future__ import annotations

import logging

import numpy as np

from pipeline.closed_loop import run_closed_loop
from pipeline.errors import ConfigError
from pipeline.parallel import forked_map
from pipeline.records import PushSweep
from pipeline.tasks import GoalSequence, PushSchedule
from stages import factories

log = logging.getLogger(__name__)


def push_run(cfg, name: str, impulse: float):
    """One pushed hold; returns (rollout, pushes applied, pushes survived)."""
    rb, task = cfg.system.robustness, cfg.system.closed_loop
    period = factories.dataset_config(cfg, rb.dataset).period
    position = [factories.state_index(cfg, n, "system.closed_loop.position") for n in task.position]
    pitch = factories.state_index(cfg, task.pitch, "system.closed_loop.pitch") if task.pitch is not None else None
    hold = GoalSequence([[task.x0[i] for i in position]], 0.0, task.target, position_index=position,
                        pitch_index=pitch, pitch_limit=task.fall_pitch_limit)
    pushes = PushSchedule(rb.push_times, impulse, rb.push_duration)
    with factories.make_plant(cfg, plant_args=factories.plain(rb.plant_args)) as plant:
        controller = factories.controller_for(cfg, name, rb.dataset, period, "robustness.models")
        roll = run_closed_loop(plant, controller, np.asarray(task.x0, dtype=np.float64),
                               period, int(round(rb.duration_s / period)), task=hold, events=pushes)
    return roll, pushes, pushes.survived(roll.fell, len(roll.t) * period)


def _push_job(job):
    """One (config, model, impulse) pushed hold, for :func:`pipeline.parallel.forked_map`."""
    return push_run(*job)


def input_asymmetry(roll, pushes: PushSchedule, window: float, torque_constant: float) -> float:
    """Mean |T_l − T_r| [N·m] (T = K·u) over the ``window`` seconds after each applied push."""
    mask = np.zeros(len(roll.t), dtype=bool)
    for t_push in pushes.applied:
        mask |= (roll.t >= t_push) & (roll.t < t_push + window)
    if not mask.any():
        return float("nan")
    return float(np.mean(np.abs(roll.u[mask, 0] - roll.u[mask, 1])) * torque_constant)


def run(cfg) -> None:
    factories.pin_threads(cfg.model.threads)
    rb = cfg.system.robustness
    if rb is None:
        raise ConfigError(f"system '{cfg.system.name}' defines no robustness experiment (system.robustness)")
    K = float(cfg.system.params.K)
    coords, catalog = factories.coordinates(cfg), factories.catalog(cfg)
    read = {"robustness": factories.plain(rb), "task": factories.plain(cfg.system.closed_loop),
            "mpc": factories.plain(cfg.mpc), "plant": cfg.system.plant,
            "plant_args": factories.plain(cfg.system.plant_args),
            "sensor_noise_std": factories.plain(cfg.system.sensor_noise_std)}
    model_path = catalog.gp_model(rb.dataset)
    models = [str(m).lower() for m in rb.models]
    # Every (model, impulse) run once: the held runs at push_impulse are the sweep's own runs at that
    # impulse where the sweep has it (the same config, plant and noise: the same rollout).
    sweep = [float(impulse) for impulse in rb.impulse_sweep]
    impulses = list(dict.fromkeys([float(rb.push_impulse), *sweep]))
    # A model whose run repeats another's (gp_select: a copy of the record it chose) reuses that run.
    shared = factories.shared_closed_loops(cfg, models, rb.dataset)
    runs = [(name, impulse) for impulse in impulses for name in models if name not in shared]
    results = dict(zip(runs, forked_map(_push_job, [(cfg, name, impulse) for name, impulse in runs], cfg.workers,
                                        progress=f"robustness {cfg.system.name}: pushed runs")))
    results.update({(name, impulse): results[(same, impulse)] for name, same in shared.items() for impulse in impulses})
    for name in models:
        roll, pushes, survived = results[(name, float(rb.push_impulse))]
        meta = {"model": name, "impulse": rb.push_impulse, "pushes": len(rb.push_times),
                "pushes_applied": len(pushes.applied), "pushes_survived": survived,
                "input_asymmetry_Nm": input_asymmetry(roll, pushes, rb.recovery_window_s, K),
                "push_times": pushes.applied, "state_names": list(coords.state_names),
                "input_names": list(coords.input_names), **({"same_run_as": shared[name]} if name in shared else {})}
        roll.write(catalog.pushed_rollout(name), config={**read, "model": name},
                   inputs=factories.model_inputs(cfg, name, rb.dataset), meta=meta)
        log.info(f"robustness: {name}: survived {survived}/{len(rb.push_times)} pushes of {rb.push_impulse} N*s, "
                 f"fell={roll.fell}, |T_l - T_r| {meta['input_asymmetry_Nm']:.3f} N*m")
    rows = []
    for impulse in sweep:
        for name in models:
            roll, _, survived = results[(name, impulse)]
            rows.append({"impulse": impulse, "model": name, "pushes": len(rb.push_times),
                         "pushes_survived": survived, "fell": roll.fell, "stop_reason": roll.stop_reason})
            log.info(f"robustness: sweep {impulse} N*s {name}: {survived}/{len(rb.push_times)} ({roll.stop_reason})")
    PushSweep(rows, {"models": models}).write(catalog.push_sweep(), config=read, inputs=[model_path])
