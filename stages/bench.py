"""bench: time one controller step (linearise + solve), fast path against the paper's formulation.

For each training size M and horizon N, the GP-MPC replays the states of the system's GP
closed loop (``data/<system>/evaluate/gp.parquet``), one controller step per state, each with
the reference the closed loop tracked at that step, with

- every form of ``QP_FORMS`` (``<form>_median_ms``, ``<form>_p99_ms``); the fast path is
  ``bench.fast_form`` (closed-form batched GP mean + Jacobian, the condensed QP by DAQP);
- paper: Jacobians by autograd through GPyTorch predictions, CVXPY problem rebuilt per step.

Exactness: each timed run is replayed once more with every QP re-solved by the Clarabel
reference (:mod:`pipeline.mpc.reference_check`); the replay must apply bit for bit the inputs
the timed run applied (so the check is on the timed states), and ``<form>_max_input_diff``
records max_t |u*_0 − u^ref_0|, ``<form>_reference_unpolished`` the steps whose reference is
not Clarabel's polished optimum (its interior point, accurate to about 1e-5 only, or none). The stage fails
(exit 2) when the fast path's exceeds ``bench.max_input_diff`` (1e-6, the issue's bound); the
other forms' figures are recorded as measured.

Both start from the same inputs and the same hyperparameters; the posterior for M points uses
the M transitions kept by agglomerative clustering of the collected set (all of them for M =
len(data)). The ratio compares medians over the same states, the first ``paper_steps`` − 1;
the fast path's own median and p99 are over all ``steps`` − 1. Also times the GP
hyperparameter fit with every ``model.engine`` (the per-task ones on one worker and on
``model.workers``), recording whether the worker count changed the fit and each run's
per-output gap in −MLL per point to GPyTorch's (``loss_gap_to_gpytorch``: negative where it
found a better optimum). Prints a table, writes ``bench.output``.
"""

from __future__ import annotations

import logging
import os
import platform
import time
from importlib import metadata

import numpy as np
import torch
from threadpoolctl import threadpool_info, threadpool_limits

from pipeline import artifacts
from pipeline.clustering import reduce_transitions
from pipeline.dynamics import GPDynamics
from pipeline.errors import PipelineError
from pipeline.gp.fit import FitSettings, fit_gps
from pipeline.gp.gpytorch_reference import GPyTorchEvaluator
from pipeline.mpc.controller import LTVMPC, QP_FORMS
from pipeline.mpc.cvxpy_reference import CvxpyLTVQP
from pipeline.mpc.reference_check import ReferenceCheckedQP
from pipeline.records import GPModel, Rollout
from stages import factories

log = logging.getLogger(__name__)

PACKAGES = ("numpy", "scipy", "torch", "gpytorch", "osqp", "cvxpy", "polars", "pyarrow")


def _replay(controller: LTVMPC, states: np.ndarray, references: np.ndarray, steps: int) -> tuple[np.ndarray, np.ndarray]:
    """Milliseconds of ``controller.step`` on the replayed states, each with its recorded
    reference, and the inputs it applied (steps, nu)."""
    controller.reset()
    times, inputs = [], []
    for k in range(steps):
        controller.set_reference(references[k % len(states)])
        t0 = time.perf_counter()
        result = controller.step(states[k % len(states)])
        times.append(time.perf_counter() - t0)
        inputs.append(result.u)
    return 1e3 * np.array(times), np.array(inputs)


def _timed_and_checked(make, form, states, references, steps: int) -> tuple[np.ndarray, float, int]:
    """Step times of ``make(form)``'s controller, max_t |u_0 − u^ref_0| over the same steps (a
    second, checked replay that must apply exactly the timed run's inputs) and the number of
    those steps whose reference is not Clarabel's polished optimum (its interior point where the
    polish was refused, or no solution)."""
    times, applied = _replay(make(form), states, references, steps)
    checked = make(ReferenceCheckedQP.of(form))
    _, replayed = _replay(checked, states, references, steps)
    if not np.array_equal(applied, replayed, equal_nan=True):
        raise PipelineError("bench: the checked replay applied other inputs than the timed run (not repeatable)")
    unpolished = sum(reference != "solved" for _, reference in checked.qp.statuses)
    return times, checked.qp.max_first_input_diff(), unpolished


def _machine(threads: int) -> dict:
    cpu = ""
    if os.path.exists("/proc/cpuinfo"):
        with open("/proc/cpuinfo") as f:
            cpu = next((line.split(":", 1)[1].strip() for line in f if line.startswith("model name")), "")
    return {"platform": platform.platform(), "python": platform.python_version(), "cpu": cpu,
            "cpu_count": os.cpu_count(), "torch_threads": torch.get_num_threads(), "blas_threads": threads,
            "blas": [{k: i.get(k) for k in ("internal_api", "num_threads", "version")} for i in threadpool_info()],
            "packages": {p: metadata.version(p) for p in PACKAGES}}


def run(cfg) -> None:
    b = cfg.bench
    task = cfg.system.closed_loop
    factories.pin_threads(b.threads)
    catalog = factories.catalog(cfg)
    with threadpool_limits(limits=int(b.threads)):
        system = factories.coordinates(cfg)
        data = factories.read_transitions(cfg, catalog.transitions(task.dataset, reading=True))
        model = factories.read_gp_model(cfg, catalog.gp_model(task.dataset))
        replay = Rollout.read(catalog.rollout("gp"))
        states, references = replay.x, replay.x_ref
        x, u, x_next = data.x, data.u, data.x_next
        meta = model.meta
        s_all = np.concatenate([x, u], axis=1)[:, meta["input_index"]]
        y_all = (x_next - x)[:, meta["output_index"]]
        rows = []
        log.info(f"bench: {cfg.system.name}, {len(states)} replayed states, threads {b.threads}")
        log.info(f"fast path: the {b.fast_form} QP; also timed: every form of pipeline.mpc.controller.QP_FORMS; "
                 "du: max |u0 - u0_ref| against the Clarabel reference on the timed states")
        log.info(f"{'M':>5} {'N':>4} {'fast p50 ms':>12} {'fast p99 ms':>12} {'fast du':>10} {'sparse p50':>11} "
                 f"{'sparse du':>10} {'paper p50 ms':>12} {'paper du':>10} {'ratio':>7}")
        for M in b.M:
            keep = np.arange(len(x)) if M >= len(x) else reduce_transitions(x, u, x_next, "agglomerative", M)
            subset = GPModel(s_all[keep], y_all[keep], meta)
            posterior = subset.posterior()
            fast_model = GPDynamics(posterior, **subset.layout())
            paper_model = GPDynamics(posterior, **subset.layout(), evaluator=GPyTorchEvaluator(posterior))
            for N in b.N:
                settings = factories.mpc_settings(cfg)
                settings = type(settings)(**{**settings.__dict__, "horizon": int(N), "first_step_iterations": 1})

                def controller(dynamics):
                    return lambda qp_class: LTVMPC(dynamics, settings, system.angle_indices, qp_class=qp_class)

                # the first step of each includes one-off set-up: dropped from the times
                times, diffs, unpolished = {}, {}, {}
                for form, qp_class in QP_FORMS.items():
                    t, diffs[form], unpolished[form] = _timed_and_checked(controller(fast_model), qp_class, states,
                                                                          references, b.steps)
                    times[form] = t[1:]
                paper, diffs["paper"], unpolished["paper"] = _timed_and_checked(controller(paper_model), CvxpyLTVQP,
                                                                                states, references, b.paper_steps)
                paper = paper[1:]
                fast = times[b.fast_form]
                same = fast[: len(paper)]  # the states the paper's formulation was timed on
                row = {"M": int(len(keep)), "N": int(N), "fast_median_ms": float(np.median(fast)),
                       "fast_p99_ms": float(np.percentile(fast, 99)), "paper_median_ms": float(np.median(paper)),
                       "ratio": float(np.median(paper) / np.median(same)), "fast_form": b.fast_form,
                       "fast_median_same_states_ms": float(np.median(same)),
                       "fast_max_input_diff": diffs[b.fast_form],
                       **{f"{form}_{stat}_ms": float(fn(t)) for form, t in times.items()
                          for stat, fn in (("median", np.median), ("p99", lambda a: np.percentile(a, 99)))},
                       **{f"{form}_max_input_diff": d for form, d in diffs.items()},
                       **{f"{form}_reference_unpolished": n for form, n in unpolished.items()}}
                rows.append(row)
                log.info(f"{row['M']:>5} {N:>4} {row['fast_median_ms']:>12.3f} {row['fast_p99_ms']:>12.3f} "
                         f"{row['fast_max_input_diff']:>10.1e} {row['sparse_median_ms']:>11.3f} "
                         f"{row['sparse_max_input_diff']:>10.1e} {row['paper_median_ms']:>12.2f} "
                         f"{row['paper_max_input_diff']:>10.1e} {row['ratio']:>7.1f}")
        fits = []
        for M in b.fit_M:
            keep = reduce_transitions(x, u, x_next, "agglomerative", min(M, len(x)))
            losses = {}
            # every engine (the per-task ones on one worker and on model.workers); gaps to GPyTorch's
            workers = sorted({1, int(cfg.model.workers)})
            runs = [(e, w) for e in ("gpytorch", "closed_form") for w in workers] + [("batched", 1)]
            for engine, w in runs:
                settings = FitSettings(restarts=b.fit_restarts, max_iter=cfg.model.max_iter,
                                       noise_floor=cfg.model.noise_floor, noise_init=cfg.model.noise_init,
                                       period=cfg.model.periodic_period, seed=cfg.seed, workers=w, engine=engine)
                t0 = time.perf_counter()
                *_, losses[engine, w] = fit_gps(s_all[keep], y_all[keep], meta["hypers"]["periodic_dims"],
                                                meta["hypers"]["rbf_dims"], settings)
                seconds = time.perf_counter() - t0
                gap = np.asarray(losses[engine, w]) - np.asarray(losses["gpytorch", 1])  # −MLL per point, per output
                fits.append({"M": int(len(keep)), "restarts": int(b.fit_restarts), "seconds": seconds,
                             "outputs": len(meta["output_index"]), "engine": engine, "workers": w,
                             "same_as_one_worker": losses[engine, w] == losses[engine, 1],
                             "loss_gap_to_gpytorch": gap.tolist()})
                log.info(f"bench: fit M={len(keep)} ({len(meta['output_index'])} outputs, {b.fit_restarts} restarts, "
                         f"{engine}, {w} worker{'s' if w > 1 else ''}): {seconds:.2f} s, "
                         f"−mll/pt minus GPyTorch's {np.array2string(gap, precision=1)}")
    result = {"system": cfg.system.name, "steps": rows, "fit": fits, "machine": _machine(int(b.threads)),
              "settings": {"qp": factories.plain(cfg.mpc.qp), "candidate": str(cfg.mpc.candidate),
                           "max_input_diff": float(b.max_input_diff),
                           "timed_steps": int(b.steps) - 1, "paper_timed_steps": int(b.paper_steps) - 1,
                           "states_from": str(catalog.rollout("gp"))}}
    artifacts.write_json_atomic(b.output, result)
    log.info(f"bench: wrote {b.output}")
    worst = max(r["fast_max_input_diff"] for r in rows) if rows else 0.0
    if not worst <= b.max_input_diff:
        raise PipelineError(f"bench: the fast path's first input is off the reference by {worst:.2e} "
                            f"(> bench.max_input_diff = {b.max_input_diff:g}); its timings are not of the right QP")
