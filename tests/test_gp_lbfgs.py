"""pipeline.gp.lbfgs (torch's L-BFGS with the strong-Wolfe line search, on numpy) against
torch.optim.LBFGS itself: the same points evaluated, in the same order, where rounding does not
take over (a convex bowl: all of them; a curved valley and GP fits: the first ones), and the same
end point, so that the closed-form fit follows the GPyTorch reference's path."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from conftest import fit_settings, periodic_targets

from pipeline.gp.fit import LBFGS_OPTIONS, NotFinite, lbfgs, lbfgs_best_iterate
from pipeline.gp.lbfgs import cubic_minimiser, minimise


def rosenbrock(x: np.ndarray) -> tuple[float, np.ndarray]:
    """Σ 100 (x_{i+1} − x_i²)² + (1 − x_i)² and its gradient."""
    a, b = x[:-1], x[1:]
    f = float(np.sum(100 * (b - a**2) ** 2 + (1 - a) ** 2))
    g = np.zeros_like(x)
    g[:-1] = -400 * a * (b - a**2) - 2 * (1 - a)
    g[1:] += 200 * (b - a**2)
    return f, g


def torch_path(f, x0: np.ndarray, max_iter: int, **options) -> list[np.ndarray]:
    """The points torch.optim.LBFGS evaluates f at, in order."""
    theta = torch.tensor(x0, requires_grad=True)
    optimizer = torch.optim.LBFGS([theta], lr=1.0, max_iter=max_iter, line_search_fn="strong_wolfe", **options)
    seen = []

    def closure():
        x = theta.detach().numpy().copy()
        seen.append(x)
        loss, grad = f(x)
        theta.grad = torch.from_numpy(grad)
        return torch.tensor(loss, dtype=torch.float64)

    optimizer.step(closure)
    return seen


def numpy_path(f, x0: np.ndarray, max_iter: int, **options) -> tuple[list[np.ndarray], np.ndarray]:
    seen = []

    def recorded(x):
        seen.append(x.copy())
        return f(x)

    return seen, minimise(recorded, x0, max_iter, **options)


def quadratic(x: np.ndarray) -> tuple[float, np.ndarray]:
    """½ xᵀHx − bᵀx + exp(x₀)/10 (a convex bowl, condition number about 30, not quadratic)."""
    H = np.diag([1.0, 3.0, 10.0, 30.0, 2.0]) + 0.3
    b = np.arange(1.0, 6.0)
    return float(0.5 * x @ H @ x - b @ x + np.exp(x[0]) / 10), H @ x - b + np.array([np.exp(x[0]) / 10, 0, 0, 0, 0])


@pytest.mark.parametrize("options", [{}, LBFGS_OPTIONS, dict(LBFGS_OPTIONS, history_size=2)])
def test_the_path_is_torchs_on_a_convex_bowl(options):
    """A well-conditioned convex function: every evaluated point torch's, to 1e-10 (measured 6e-12
    at most), and the same number of evaluations."""
    x0 = np.array([2.0, -1.0, 0.5, 3.0, -2.0])
    ref = torch_path(quadratic, x0, 100, **options)
    seen, final = numpy_path(quadratic, x0, 100, **options)
    assert len(seen) == len(ref) > 10
    np.testing.assert_allclose(np.array(seen), np.array(ref), rtol=0, atol=1e-10)
    np.testing.assert_allclose(quadratic(final)[1], 0.0, atol=1e-4)  # torch's default tolerances stop at 2e-5


@pytest.mark.parametrize("options", [LBFGS_OPTIONS, dict(LBFGS_OPTIONS, history_size=3)])
def test_the_path_is_torchs_on_a_curved_valley(options):
    """Rosenbrock in 6-D: the same number of evaluations, the first 12 torch's to 1e-12; the
    valley then amplifies the last bits (measured at most 5e-8), so the rest to 1e-6; both end at
    its minimum x = 1."""
    x0 = np.array([-1.2, 1.0, -1.2, 1.0, -0.5, 0.3])
    ref = torch_path(rosenbrock, x0, 300, **options)
    seen, final = numpy_path(rosenbrock, x0, 300, **options)
    assert len(seen) == len(ref) > 50
    np.testing.assert_allclose(np.array(seen[:12]), np.array(ref[:12]), rtol=0, atol=1e-12)
    np.testing.assert_allclose(np.array(seen), np.array(ref), rtol=0, atol=1e-6)
    np.testing.assert_allclose(final, 1.0, atol=1e-4)


@pytest.mark.parametrize(("points", "floor", "output"), [(60, 1e-4, 0), (40, 1e-2, 1)])
def test_a_gp_fit_ends_where_torchs_does(points, floor, output):
    """A GP fit's −MLL (NegMLL, the closed-form fit's objective) from a fit's start, the fits'
    options: the first evaluations are torch's to 1e-12 (the line search's cubic fits then amplify
    rounding: 1e-13 by the 4th, 1e-9 to 1e-3 at the end), the same number of evaluations, and the
    end point's loss torch's to 1e-9 (measured 2e-13 and 5e-13)."""
    from pipeline.gp.fit import _band, _initial_lengthscales
    from pipeline.gp.fit_batched import initial_theta, objective_for
    from pipeline.gp.mll_numpy import NegMLL

    s, y = periodic_targets(points, 2)
    y = y + 0.05 * np.random.default_rng(1).normal(size=y.shape)
    settings = fit_settings(noise_floor=floor)
    x = torch.as_tensor(s)
    band = _band(s, [0], [1, 2], settings)
    yo = (y[:, output] - y[:, output].mean()) / y[:, output].std()
    batched = objective_for(x, torch.as_tensor(yo)[None], [0], [1, 2], settings, band, None)
    start = _initial_lengthscales(np.ptp(s, 0), [0], [1, 2], settings, np.random.default_rng([0, 0]))[0]
    theta0 = initial_theta(batched, [start], settings, band)[0].numpy()
    objective = NegMLL(batched)
    ref = torch_path(objective, theta0, 200, **LBFGS_OPTIONS)
    seen, final = numpy_path(objective, theta0, 200, **LBFGS_OPTIONS)
    assert len(seen) == len(ref)
    np.testing.assert_allclose(np.array(seen[:3]), np.array(ref[:3]), rtol=0, atol=1e-12)
    assert objective(final)[0] == pytest.approx(objective(ref[-1])[0], abs=1e-9)


def test_cubic_minimiser_of_a_cubic_is_its_minimum():
    """Through the values and slopes of c(t) = (t − 1)³ − 3(t − 1) + 2 at t = 0 and 3: its local
    minimum t = 2; clipped to given bounds; the midpoint where the cubic has no minimum."""
    def c(t):
        return (t - 1) ** 3 - 3 * (t - 1) + 2, 3 * (t - 1) ** 2 - 3

    (f1, g1), (f2, g2) = c(0.0), c(3.0)
    assert cubic_minimiser(0.0, f1, g1, 3.0, f2, g2) == pytest.approx(2.0, abs=1e-12)
    assert cubic_minimiser(0.0, f1, g1, 3.0, f2, g2, bounds=(0.0, 1.5)) == 1.5
    # t³ + t through t = 0 and 1 (values 0, 2; slopes 1, 4) is strictly increasing: no minimum,
    # d1² − g1 g2 = 0 − 4 < 0, so the midpoint
    assert cubic_minimiser(0.0, 0.0, 1.0, 1.0, 2.0, 4.0) == pytest.approx(0.5)


@pytest.mark.parametrize("case", [
    (0.0, 1.0, -2.0, 1.0, 0.5, 1.0, None),            # an ordinary bracket
    (0.015236169497028274, -3.9600168584586677, -1.9353518900353998e-07, 0.2613946196217065, -3.96001632258431,
     -1.5187057621063644e-07, None),
    (0.0, -3.960017007999349, -2.3800713546027626e-07, 0.022125122483612758, -3.9600162154225123,
     -2.3109567051938624e-07, None),
    (0.0, 0.0, -1.0, 2.0, -2.0, -1.0, (2.02, 20.0)),  # a straight line: equal slopes, zero denominator
    (0.0, 0.0, -1.0, 2.0, -2.0, float("nan"), (2.02, 20.0)),  # a NaN slope
    (1.0, 0.0, -1.0, 1.0, 0.0, -1.0, None),           # x1 = x2: 0/0
    (3.0, 1.0, 2.0, 0.0, 4.0, -3.0, None),            # x1 > x2
])
def test_cubic_minimiser_is_torchs(case):
    """The same step as torch's _cubic_interpolate, bit for bit (on 0-d tensors, where division by
    zero gives ±inf and comparisons with NaN are false), including the degenerate brackets; the
    ordinary brackets are ones a pendulum fit's line search met, where (3Δf)/Δx and 3(Δf/Δx)
    differ in the last bit."""
    from torch.optim.lbfgs import _cubic_interpolate

    *args, bounds = case
    ref = _cubic_interpolate(*[torch.tensor(a, dtype=torch.float64) for a in args], bounds=bounds)
    got = cubic_minimiser(*args, bounds=bounds)
    ref = float(ref)
    assert (np.isnan(got) and np.isnan(ref)) or got == ref  # bit for bit: the same operations in the same order


def huber(x: np.ndarray) -> tuple[float, np.ndarray]:
    """Σ huber(x − 10): linear beyond 1 of the minimum, quadratic within (equal slopes along a
    line search on the linear part: the cubic's zero denominator)."""
    r = x - 10.0
    a = np.abs(r)
    return float(np.sum(np.where(a <= 1, 0.5 * r * r, a - 0.5))), np.where(a <= 1, r, np.sign(r))


def test_a_straight_stretch_is_searched_as_torch_does():
    """From x = 0 the line search runs along Huber's linear part (equal slopes): torch divides by
    zero in 0-d tensors and clips the ±inf step; so must the port (it raised ZeroDivisionError)."""
    x0 = np.array([0.0])
    ref = torch_path(huber, x0, 50)
    seen, final = numpy_path(huber, x0, 50)
    assert len(seen) == len(ref)
    np.testing.assert_allclose(np.array(seen), np.array(ref), rtol=0, atol=1e-12)
    np.testing.assert_allclose(final, [10.0], atol=1e-9)


def test_best_iterate_survives_a_non_finite_evaluation():
    """The sixth evaluation is not finite: the run stops and the best of the five finite ones is
    returned with its loss (the fits' NotPSDError behaviour)."""
    calls = []

    def f(x):
        calls.append(x.copy())
        if len(calls) == 6:
            return float("inf"), np.full_like(x, np.nan)
        return rosenbrock(x)

    theta, loss = lbfgs_best_iterate(np.array([-1.2, 1.0]), f, 100)
    losses = [rosenbrock(c)[0] for c in calls[:5]]
    assert len(calls) == 6 and loss == min(losses)
    np.testing.assert_array_equal(theta, calls[int(np.argmin(losses))])
    assert issubclass(NotFinite, RuntimeError) and lbfgs([torch.zeros(1, requires_grad=True)], 5).defaults[
        "history_size"] == LBFGS_OPTIONS["history_size"]
