"""Shared builders for the diffgp test suite.

Only small, reusable helpers live here: the pendulum under test, synthetic data, GP fits,
finite differences, Hydra composition, the CLI runner and random LTV-QP instances.
"""

from __future__ import annotations

import functools
import os
import subprocess
import sys
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import pipeline  # noqa: F401  first: it pins the numerical kernels (pipeline.CPU_NEUTRAL_NUMERICS) before they load

import numpy as np
import pytest
import torch

# One torch thread, as the stages pin it (model.threads): fits repeat bit for bit and two
# cores are not oversubscribed.
torch.set_num_threads(1)

ROOT = Path(__file__).resolve().parents[1]
CONF_DIR = ROOT / "conf"

# The pendulum of conf/system/pendulum.yaml and its closed-form constants.
PARAMS = {"mass": 0.25, "length": 0.5, "gravity": 9.81}
G_OVER_L = 9.81 / 0.5  # 19.62 1/s²
INV_ML2 = 1.0 / (0.25 * 0.5**2)  # 16 1/(kg m²)


def pendulum():
    from pipeline.systems import Pendulum

    return Pendulum(**PARAMS)


def analytic_jacobian(x: np.ndarray) -> np.ndarray:
    """∂f/∂x of θ̈ = (g/l) sin θ + u/(m l²): [[0, 1], [(g/l) cos θ, 0]] for rows x (n, 2)."""
    x = np.atleast_2d(x)
    J = np.zeros((x.shape[0], 2, 2))
    J[:, 0, 1] = 1.0
    J[:, 1, 0] = G_OVER_L * np.cos(x[:, 0])
    return J


def rk4_transitions(n: int, period: float, rng: np.random.Generator, state_low, state_high,
                    input_low, input_high, substeps: int = 20):
    """x ~ U, u ~ U, x_next by the RK4 pendulum over one hold ``period``: (x, u, x_next)."""
    x = rng.uniform(state_low, state_high, size=(n, len(state_low)))
    u = rng.uniform(input_low, input_high, size=(n, len(input_low)))
    return x, u, pendulum().step_numpy(x, u, period, substeps)


def fit_settings(**overrides):
    from pipeline.gp.fit import FitSettings

    kw = {"restarts": 1, "max_iter": 100, "noise_floor": 1e-8, "noise_init": 1e-4,
          "period": 2 * np.pi, "seed": 0}
    kw.update(overrides)
    return FitSettings(**kw)


def periodic_targets(n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """s = [θ, v, w] uniform on [−π, π] × [−2, 2] × [−1, 1]; two targets 2π-periodic in θ, with a
    slope and curvature in v, w (the GP-mean and batched-fit tests' pendulum-like data)."""
    rng = np.random.default_rng(seed)
    s = rng.uniform([-np.pi, -2.0, -1.0], [np.pi, 2.0, 1.0], (n, 3))
    y = np.column_stack([np.sin(s[:, 0]) + 0.8 * s[:, 1] + 0.3 * s[:, 1] * np.cos(2 * s[:, 0]),
                         3.0 + np.cos(s[:, 0]) * s[:, 2] - 0.2 * s[:, 1] ** 2 - 1.5 * s[:, 2]])
    return s, y


def central_jacobian(fn, s: np.ndarray, eps: float) -> np.ndarray:
    """Central differences of ``fn`` (Q, d) -> (Q, o), row by row: (Q, o, d)."""
    s = np.asarray(s, dtype=np.float64)
    base = fn(s)
    jac = np.zeros(base.shape + (s.shape[1],))
    for j in range(s.shape[1]):
        step = np.zeros_like(s)
        step[:, j] = eps
        jac[..., j] = (fn(s + step) - fn(s - step)) / (2 * eps)
    return jac


def random_hypers(rng: np.random.Generator, n_out: int, periodic_dims, rbf_dims):
    """Random but well-scaled KernelHypers (periods ≠ 2π so a wrong period would show)."""
    from pipeline.gp.kernel import KernelHypers

    p, r = len(periodic_dims), len(rbf_dims)
    return KernelHypers.from_dict({
        "periodic_dims": list(periodic_dims), "rbf_dims": list(rbf_dims),
        "outputscale": rng.uniform(0.5, 2.0, n_out).tolist(),
        "periodic_lengthscale": rng.uniform(0.3, 2.0, (n_out, p)).tolist(),
        "period": rng.uniform(1.0, 5.0, (n_out, p)).tolist(),
        "rbf_lengthscale": rng.uniform(0.5, 3.0, (n_out, r)).tolist(),
        "noise": rng.uniform(1e-4, 1e-2, n_out).tolist(),
    })


def gpytorch_kernel(h, o: int):
    """GPyTorch's ScaleKernel(Periodic(P) * RBF(R)) carrying output ``o``'s hyperparameters."""
    import gpytorch

    parts = []
    P, R = list(h.periodic_dims), list(h.rbf_dims)
    if P:
        per = gpytorch.kernels.PeriodicKernel(active_dims=tuple(P), ard_num_dims=len(P)).double()
        per.lengthscale = h.periodic_lengthscale[o].reshape(1, -1)
        per.period_length = h.period[o].reshape(1, -1)
        parts.append(per)
    if R:
        rbf = gpytorch.kernels.RBFKernel(active_dims=tuple(R), ard_num_dims=len(R)).double()
        rbf.lengthscale = h.rbf_lengthscale[o].reshape(1, -1)
        parts.append(rbf)
    base = parts[0] if len(parts) == 1 else gpytorch.kernels.ProductKernel(*parts)
    kern = gpytorch.kernels.ScaleKernel(base).double()
    kern.outputscale = h.outputscale[o]
    return kern


@dataclass
class FittedGP:
    x: np.ndarray
    u: np.ndarray
    x_next: np.ndarray
    hypers: object
    y_mean: np.ndarray
    y_std: np.ndarray
    posterior: object
    dynamics: object
    period: float


@pytest.fixture(scope="session")
def pendulum_gp() -> FittedGP:
    """A well-fitted phase GP: 60 unactuated RK4 transitions of 0.01 s, s = [θ, θ̇], periodic θ."""
    from pipeline.dynamics import GPDynamics
    from pipeline.gp.fit import fit_gps
    from pipeline.gp.posterior import GPPosterior

    period = 0.01
    x, u, x_next = rk4_transitions(60, period, np.random.default_rng(0), [-np.pi, -5.0], [np.pi, 5.0],
                                   [0.0], [0.0])
    hypers, y_mean, y_std, _ = fit_gps(x, x_next - x, [0], [1], fit_settings(restarts=3, max_iter=200))
    posterior = GPPosterior(x, x_next - x, hypers, y_mean, y_std)
    dynamics = GPDynamics(posterior, [0, 1], nx=2, nu=1, period=period)
    return FittedGP(x, u, x_next, hypers, y_mean, y_std, posterior, dynamics, period)


# --- Hydra ------------------------------------------------------------------------------------
@contextmanager
def compose_config(overrides=(), config_dir: Path | str = CONF_DIR):
    """``hydra.compose`` of conf/config.yaml (or a copy) with ``overrides``; GlobalHydra cleared after."""
    from hydra import compose, initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra

    from pipeline.config import register_configs

    register_configs()
    GlobalHydra.instance().clear()
    try:
        with initialize_config_dir(config_dir=str(Path(config_dir).resolve()), version_base="1.3"):
            yield compose(config_name="config", overrides=list(overrides))
    finally:
        GlobalHydra.instance().clear()


# --- CLI --------------------------------------------------------------------------------------
def run_cli(*args: str, cwd: Path | str = ROOT, check: bool = False, timeout: float = 300):
    """``python -m pipeline *args`` in a subprocess; returns the CompletedProcess (text)."""
    env = {**os.environ, "HYDRA_FULL_ERROR": "0"}
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT), env.get("PYTHONPATH", "")]).rstrip(os.pathsep)
    proc = subprocess.run([sys.executable, "-m", "pipeline", *args], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=timeout)
    if check and proc.returncode != 0:
        raise AssertionError(f"pipeline {' '.join(args)} exited {proc.returncode}\n"
                             f"stdout:\n{proc.stdout[-3000:]}\nstderr:\n{proc.stderr[-3000:]}")
    return proc


@dataclass
class MainResult:
    code: int
    stdout: str
    stderr: str


def run_main(*args: str) -> MainResult:
    """The entry point ``pipeline.cli.main`` in this process, as ``python -m pipeline *args``:
    its exit status (0 if it returned) and what it printed."""
    import contextlib
    import io

    from hydra.core.global_hydra import GlobalHydra

    from pipeline import cli

    out, err, argv = io.StringIO(), io.StringIO(), sys.argv
    GlobalHydra.instance().clear()
    sys.argv = ["pipeline", *args]
    try:
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            cli.main()
        code = 0
    except SystemExit as exc:
        code = exc.code if isinstance(exc.code, int) else 1
    finally:
        sys.argv = argv
        GlobalHydra.instance().clear()
    return MainResult(code, out.getvalue(), err.getvalue())


def assert_one_error_line(stderr: str, start: str = "error: ") -> str:
    """Exactly one line on stderr, starting with ``start``; returns it."""
    lines = stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith(start), stderr
    return lines[0]


def csv_lines(path: Path) -> list[str]:
    """A CSV log's lines, newlines kept (line 0: the header)."""
    return path.read_text().splitlines(keepends=True)


def set_csv_cell(path: Path, row: int, column: str, text: str) -> None:
    """Replace the cell of data row ``row`` (0: the line after the header) in ``column`` by ``text``."""
    lines = csv_lines(path)
    j = lines[0].rstrip("\n").split(",").index(column)
    cells = lines[row + 1].rstrip("\n").split(",")
    cells[j] = text
    lines[row + 1] = ",".join(cells) + "\n"
    path.write_text("".join(lines))


def tree(root: Path) -> dict[str, str | None]:
    """Every entry under ``root``: sha256 of files, None for folders ({} if absent)."""
    import hashlib

    root = Path(root)
    if root.is_file():
        return {root.name: hashlib.sha256(root.read_bytes()).hexdigest()}
    return {p.relative_to(root).as_posix(): hashlib.sha256(p.read_bytes()).hexdigest() if p.is_file() else None
            for p in sorted(root.rglob("*"))} if root.exists() else {}


# --- LTV-QP instances -------------------------------------------------------------------------
@dataclass
class LTVInstance:
    nx: int
    nu: int
    N: int
    Q: np.ndarray
    R: np.ndarray
    Q_f: np.ndarray
    x0: np.ndarray
    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    x_ref: np.ndarray
    x_lo: np.ndarray
    x_hi: np.ndarray
    u_lo: np.ndarray
    u_hi: np.ndarray


def random_ltv_instance(rng: np.random.Generator, nx: int, nu: int, N: int, edit=None) -> LTVInstance:
    """A feasible random LTV-MPC QP: random (A_k, B_k, C_k), box inputs, some finite state bounds.

    Feasible by construction: the finite state bounds (on ~30 % of the (k, i) entries, never
    k = 0) are a random margin of 0.1–0.8 around the rollout of a random admissible input, so
    that trajectory satisfies them; being tight, some of them bind at the optimum.
    ``edit(A, B)``, if given, changes the model in place before that rollout.
    """
    A = np.eye(nx)[None] + 0.3 * rng.standard_normal((N, nx, nx))
    B = rng.standard_normal((N, nx, nu))
    if edit is not None:
        edit(A, B)
    C = 0.1 * rng.standard_normal((N, nx))
    Q = np.diag(rng.uniform(0.5, 2.0, nx))
    R = np.diag(rng.uniform(0.05, 0.5, nu))
    Q_f = np.diag(rng.uniform(2.0, 10.0, nx))
    x0 = rng.uniform(-1.0, 1.0, nx)
    x_ref = rng.uniform(-1.0, 1.0, nx)
    u_max = rng.uniform(0.05, 0.25, nu)
    u_lo = np.tile(-u_max, (N, 1))
    u_hi = np.tile(u_max, (N, 1))
    u_feas = rng.uniform(u_lo, u_hi)
    x_feas = np.empty((N + 1, nx))
    x_feas[0] = x0
    for k in range(N):
        x_feas[k + 1] = A[k] @ x_feas[k] + B[k] @ u_feas[k] + C[k]
    x_lo = np.full((N + 1, nx), -np.inf)
    x_hi = np.full((N + 1, nx), np.inf)
    mask = rng.random((N + 1, nx)) < 0.3
    mask[0] = False  # x_0 is fixed by the equality
    x_lo[mask] = x_feas[mask] - rng.uniform(0.1, 0.8, mask.sum())
    x_hi[mask] = x_feas[mask] + rng.uniform(0.1, 0.8, mask.sum())
    return LTVInstance(nx, nu, N, Q, R, Q_f, x0, A, B, C, x_ref, x_lo, x_hi, u_lo, u_hi)


# --- Segway -----------------------------------------------------------------------------------
@functools.lru_cache(maxsize=1)
def _segway_params() -> tuple:
    from omegaconf import OmegaConf

    with compose_config(["system=segway_sim"]) as cfg:
        return tuple(OmegaConf.to_container(cfg.system.params, resolve=True).items())


def segway_params() -> dict:
    """The 13 physical parameters of the composed ``system=segway_sim`` (shared/reference/segway.md)."""
    return dict(_segway_params())


def segway():
    from pipeline.systems import Segway

    return Segway(**segway_params())
