"""The Clarabel reference's polish (pipeline.mpc.clarabel_reference): it tries several active-set
guesses and keeps the first whose KKT solve verifies, so a bound that sits within the first
guess's threshold without being active no longer leaves the reference at its interior point."""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from pipeline.mpc import clarabel_reference as ref


def _box_qp(target: np.ndarray, hi: np.ndarray):
    """min ½‖z − target‖² s.t. z ≤ hi: the optimum is min(target, hi), active where target > hi."""
    n = target.size
    P = sp.eye(n, format="csc")
    eq = sp.csr_matrix((0, n))
    return P, -target, eq, np.zeros(0), sp.eye(n, format="csr"), hi


def test_a_near_but_inactive_bound_is_polished_by_a_later_guess():
    """Coordinate 0 is 5e-7 inside its bound at the optimum (inactive); coordinate 1 is active.
    The first guess (1e-6) takes both as active and fails the check; a tighter guess verifies
    and gives the exact optimum."""
    target, hi = np.array([1.0 - 5e-7, 3.0]), np.array([1.0, 2.0])
    P, q, eq, b_eq, ineq, b_ineq = _box_qp(target, hi)
    z_interior = np.array([1.0 - 5e-7 - 1e-9, 2.0 - 1e-9])  # an interior point's answer near the optimum
    assert ref._polish_on(P, q, eq, b_eq, ineq, b_ineq, np.array([0, 1])) is None  # the 1e-6 guess
    polished = ref._polish(P, q, eq, b_eq, ineq, b_ineq, z_interior)
    np.testing.assert_allclose(polished, np.minimum(target, hi), rtol=0, atol=1e-14)


def test_a_bound_just_outside_the_first_guess_is_found_by_a_looser_one():
    """The interior point stopped 5e-6 inside an active bound (outside the 1e-6 guess): the 1e-6
    and 1e-8 guesses leave it free and fail feasibility; the 1e-4 guess verifies and gives the
    exact optimum."""
    target, hi = np.array([2.0, 0.5]), np.array([1.0, 1.0])
    P, q, eq, b_eq, ineq, b_ineq = _box_qp(target, hi)
    polished = ref._polish(P, q, eq, b_eq, ineq, b_ineq, np.array([1.0 - 5e-6, 0.5]))
    np.testing.assert_allclose(polished, [1.0, 0.5], rtol=0, atol=1e-14)


def test_a_looser_guess_does_not_pin_an_inactive_bound():
    """Weights (1e4, 1, 1): coordinate 1's optimum is 5e-5 inside its bound (inactive) while the
    others are active, and the interior point sits 5e-6 inside those. Only the 1e-4 guess makes the
    active set feasible, and it also takes coordinate 1 as active, with λ₁ = −5e-5: a small wrong
    sign next to multipliers of 1e4. That point (off by 5e-5) must be refused, not returned as the
    polished optimum (a tolerance relative to the largest multiplier at 1e-7 accepted it)."""
    w, target, hi = np.array([1e4, 1.0, 1.0]), np.array([2.0, 1.0 - 5e-5, 3.0]), np.array([1.0, 1.0, 2.0])
    P = sp.diags(w, format="csc")
    z_interior = np.array([1 - 5e-6, 1 - 5e-5, 2 - 5e-6])
    polished = ref._polish(P, -w * target, sp.csr_matrix((0, 3)), np.zeros(0), sp.eye(3, format="csr"), hi,
                           z_interior)
    assert polished is None or np.abs(polished - np.minimum(target, hi)).max() <= 1e-12


def test_the_polish_refuses_when_no_guess_verifies():
    """An answer far from the optimum (every coordinate 0.5 inside its bound, so every guess
    leaves the active coordinate 1 free) is not 'polished' into a wrong point: None."""
    target, hi = np.array([0.0, 3.0]), np.array([1.0, 2.0])
    P, q, eq, b_eq, ineq, b_ineq = _box_qp(target, hi)
    assert ref._polish(P, q, eq, b_eq, ineq, b_ineq, np.array([0.5, 1.5])) is None
