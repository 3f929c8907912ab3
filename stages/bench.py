"""bench: time one controller step (linearise + solve), fast path against the paper's formulation.

For each training size M and horizon N, the GP-MPC replays the states of the system's GP
closed loop (``data/<system>/evaluate/gp.parquet``), one controller step per state, with

- fast: closed-form batched mean + Jacobian on cached features, OSQP called directly on a
  fixed sparsity pattern with warm start, in the configured ``mpc.qp_form`` (and, as a second
  column, the condensed form :class:`pipeline.mpc.condensed.CondensedLTVQP`);
- paper: Jacobians by autograd through GPyTorch predictions, CVXPY problem rebuilt per step.

Both start from the same inputs and the same hyperparameters; the posterior for M points uses
the M transitions kept by agglomerative clustering of the collected set (all of them for M =
len(data)). Also times the GP hyperparameter fit. Prints a table, writes ``bench.output``.
"""

from __future__ import annotations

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
from pipeline.gp.fit import FitSettings, fit_gps
from pipeline.gp.gpytorch_reference import GPyTorchEvaluator
from pipeline.mpc.condensed import CondensedLTVQP
from pipeline.mpc.controller import LTVMPC
from pipeline.mpc.cvxpy_reference import CvxpyLTVQP
from stages import common

PACKAGES = ("numpy", "scipy", "torch", "gpytorch", "osqp", "cvxpy", "polars", "pyarrow")


def _time_steps(controller: LTVMPC, states: np.ndarray, steps: int) -> np.ndarray:
    controller.reset()
    out = []
    for k in range(steps):
        t0 = time.perf_counter()
        controller.step(states[k % len(states)])
        out.append(time.perf_counter() - t0)
    return 1e3 * np.array(out)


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
    common.pin_threads(b.threads)
    with threadpool_limits(limits=int(b.threads)):
        system = common.system_model(cfg)
        data = artifacts.read_artifact(common.collected(cfg, task.dataset, reading=True), artifacts.TRANSITIONS)
        model = artifacts.read_artifact(common.fitted(cfg, task.dataset), artifacts.GP_MODEL)
        states = artifacts.to_numpy(
            artifacts.read_artifact(common.evaluated(cfg, "gp"), artifacts.CLOSED_LOOP).frame, "x")
        x, u, x_next = (artifacts.to_numpy(data.frame, c) for c in ("x", "u", "x_next"))
        meta = model.meta
        s_all = np.concatenate([x, u], axis=1)[:, meta["input_index"]]
        y_all = (x_next - x)[:, meta["output_index"]]
        kin = tuple(meta["kinematics"]) if meta.get("kinematics") else None
        rows = []
        print(f"bench: {cfg.system.name}, {len(states)} replayed states, threads {b.threads}")
        print(f"{'M':>5} {'N':>4} {'fast p50 ms':>12} {'fast p99 ms':>12} {'condensed p50':>14} "
              f"{'paper p50 ms':>13} {'ratio':>7}")
        for M in b.M:
            keep = np.arange(len(x)) if M >= len(x) else reduce_transitions(x, u, x_next, "agglomerative", M)
            posterior = common.posterior_from(s_all[keep], y_all[keep], meta)
            fast_model = GPDynamics(posterior, meta["input_index"], system.nx, system.nu, meta["period"],
                                    meta["output_index"], kin)
            paper_model = GPDynamics(posterior, meta["input_index"], system.nx, system.nu, meta["period"],
                                     meta["output_index"], kin, evaluator=GPyTorchEvaluator(posterior))
            for N in b.N:
                settings = common.mpc_settings(cfg)
                settings = type(settings)(**{**settings.__dict__, "horizon": int(N), "first_step_iterations": 1})
                fast = _time_steps(LTVMPC(fast_model, settings, system.angle_indices), states, b.steps)
                condensed = _time_steps(LTVMPC(fast_model, settings, system.angle_indices,
                                               qp_class=CondensedLTVQP), states, b.steps)[1:]
                paper = _time_steps(LTVMPC(paper_model, settings, system.angle_indices, qp_class=CvxpyLTVQP),
                                    states, b.paper_steps)
                fast, paper = fast[1:], paper[1:]  # the first step includes one-off set-up
                row = {"M": int(len(keep)), "N": int(N), "fast_median_ms": float(np.median(fast)),
                       "fast_p99_ms": float(np.percentile(fast, 99)), "paper_median_ms": float(np.median(paper)),
                       "ratio": float(np.median(paper) / np.median(fast)), "fast_form": settings.qp_form,
                       "condensed_median_ms": float(np.median(condensed)),
                       "condensed_p99_ms": float(np.percentile(condensed, 99))}
                rows.append(row)
                print(f"{row['M']:>5} {N:>4} {row['fast_median_ms']:>12.3f} {row['fast_p99_ms']:>12.3f} "
                      f"{row['condensed_median_ms']:>14.3f} {row['paper_median_ms']:>13.2f} {row['ratio']:>7.1f}")
        fits = []
        for M in b.fit_M:
            keep = reduce_transitions(x, u, x_next, "agglomerative", min(M, len(x)))
            settings = FitSettings(restarts=b.fit_restarts, max_iter=cfg.model.max_iter,
                                   noise_floor=cfg.model.noise_floor, noise_init=cfg.model.noise_init,
                                   period=cfg.model.periodic_period, seed=cfg.seed)
            periodic = meta["hypers"]["periodic_dims"]
            rbf = meta["hypers"]["rbf_dims"]
            t0 = time.perf_counter()
            fit_gps(s_all[keep], y_all[keep], periodic, rbf, settings)
            seconds = time.perf_counter() - t0
            fits.append({"M": int(len(keep)), "restarts": int(b.fit_restarts), "seconds": seconds,
                         "outputs": len(meta["output_index"])})
            print(f"bench: fit M={len(keep)} ({len(meta['output_index'])} outputs, {b.fit_restarts} restarts): "
                  f"{seconds:.2f} s")
    result = {"system": cfg.system.name, "steps": rows, "fit": fits, "machine": _machine(int(b.threads)),
              "settings": {"qp": common.plain(cfg.mpc.qp), "candidate": cfg.mpc.candidate,
                           "timed_steps": int(b.steps) - 1, "paper_timed_steps": int(b.paper_steps) - 1,
                           "states_from": str(common.evaluated(cfg, "gp"))}}
    artifacts.write_json_atomic(b.output, result)
    print(f"bench: wrote {b.output}")
