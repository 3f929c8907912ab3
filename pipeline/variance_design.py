"""Uncertainty-driven data collection: each next sample where the GP knows least along the plans
its own MPC makes.

From ``initial`` uniform draws of the state-input box, repeat until there are n transitions:

1. fit the GP on the transitions so far;
2. run the task's closed loop with the GP-MPC *in the GP's own mean model* for ``steps`` steps
   (imagined: no plant interaction), keeping every step's plan (x_k, u_k), k = 0 … N − 1;
3. score each plan point inside the box (angle states wrapped into it) by its relative
   posterior variance Σ_i σ_i²(s) / σ_f,i², σ_f,i² output i's prior variance (so outputs of
   different units weigh alike; 0 at a training point without noise, n_out far from the data;
   the kernel's variance: with an affine prior mean its weights' share is left out of both);
4. hold the best point's input from its state for one period on the plant: one new transition.

The plant is touched only for the n transitions kept, as the box designs touch it, so the
curves compare designs at equal data. Deterministic: ties go to the earliest plan point.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

import numpy as np

from pipeline.plants.base import Plant
from pipeline.records import GPModel
from pipeline.sampling import sample_uniform_transitions


@dataclass(frozen=True)
class Box:
    """The state-input box [state_low, state_high] × [input_low, input_high]; ``angles``: the
    indices of angle states (a plan point is wrapped into the box's 2π window before the test)."""

    state_low: np.ndarray
    state_high: np.ndarray
    input_low: np.ndarray
    input_high: np.ndarray
    angles: tuple[int, ...] = ()

    def wrap(self, x: np.ndarray) -> np.ndarray:
        """x (Q, nx) with each angle state moved by 2π k into [state_low, state_low + 2π)."""
        x = np.array(x, dtype=np.float64)
        for i in self.angles:
            x[:, i] = self.state_low[i] + np.mod(x[:, i] - self.state_low[i], 2 * math.pi)
        return x

    def inside(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """(Q,) bool: the point lies in the box (bounds included)."""
        return ((x >= self.state_low) & (x <= self.state_high)).all(1) & (
            (u >= self.input_low) & (u <= self.input_high)).all(1)


def relative_variance(record: GPModel, x: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Σ_i σ_i²(s) / σ_f,i² (Q,) at s = [x; u][input_index]: the posterior variance of each learned
    increment as a fraction of its prior variance, summed over the outputs."""
    posterior = record.posterior()
    s = np.concatenate([np.atleast_2d(x), np.atleast_2d(u)], axis=1)[:, record.layout()["input_index"]]
    prior = np.asarray(posterior.hypers.outputscale, dtype=np.float64) * np.asarray(posterior.y_std) ** 2
    return (posterior.variance(s) / prior).sum(1)


def imagined_plans(controller, model, x0: np.ndarray, steps: int) -> tuple[np.ndarray, np.ndarray]:
    """Every step's plan points (x_k, u_k), k < N, of ``steps`` steps of ``controller`` closed on
    ``model`` (x⁺ = model.predict(x, u)) from x0: arrays (steps · N, nx), (steps · N, nu); the
    run stops early where the model predicts a non-finite state."""
    xs, us, x = [], [], np.asarray(x0, dtype=np.float64)
    for _ in range(steps):
        step = controller.step(x)
        xs.append(step.plan_x[:-1])
        us.append(step.plan_u)
        with np.errstate(over="ignore", invalid="ignore"):  # a diverging imagined run ends here, said by the NaN
            x = model.predict(x, step.u)[0]
        if not np.isfinite(x).all():
            break
    return np.concatenate(xs), np.concatenate(us)


def most_uncertain(record: GPModel, box: Box, x: np.ndarray, u: np.ndarray) -> tuple[int, float] | None:
    """The index of the plan point inside ``box`` with the largest :func:`relative_variance`
    (the first of equals) and that variance, None if none is inside."""
    x = box.wrap(x)
    ok = np.flatnonzero(box.inside(x, u) & np.isfinite(x).all(1))
    if ok.size == 0:
        return None
    score = relative_variance(record, x[ok], u[ok])
    best = int(np.argmax(score))
    return int(ok[best]), float(score[best])


def sample_by_variance(plant: Plant, n: int, period: float, box: Box, initial: int, rng: np.random.Generator,
                       fit: Callable[[np.ndarray, np.ndarray, np.ndarray], GPModel],
                       plans: Callable[[GPModel], tuple[np.ndarray, np.ndarray]],
                       progress: Callable[[int], None] | None = None):
    """n transitions (x, u, x_next) by the module's loop: ``initial`` uniform draws from ``rng``,
    then one at a time; ``fit(x, u, x_next)`` returns the GP record, ``plans(record)`` its
    imagined plan points (:func:`imagined_plans`). Where no plan point is inside the box, the next
    sample is a uniform draw. Returns x (n, nx), u (n, nu), x_next (n, nx) and per sample its
    source: ``"uniform"`` or the relative variance it was chosen at."""
    x, u, x_next = sample_uniform_transitions(plant, initial, period, box.state_low, box.state_high,
                                              box.input_low, box.input_high, rng)
    sources: list[str | float] = ["uniform"] * initial
    while len(x) < n:
        record = fit(x, u, x_next)
        px, pu = plans(record)
        best = most_uncertain(record, box, px, pu)
        if best is None:
            (xi,), (ui,), (xi_next,) = sample_uniform_transitions(plant, 1, period, box.state_low, box.state_high,
                                                                  box.input_low, box.input_high, rng)
            sources.append("uniform")
        else:
            k, score = best
            xi, ui = box.wrap(px[k:k + 1])[0], pu[k]
            plant.reset(xi)
            xi_next = plant.step(ui, period)
            sources.append(score)
        x, u, x_next = np.vstack([x, xi]), np.vstack([u, ui]), np.vstack([x_next, xi_next])
        if progress is not None:
            progress(len(x))
    return x, u, x_next, sources
