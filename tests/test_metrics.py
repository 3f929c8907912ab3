"""Metrics on hand-made arrays."""

from __future__ import annotations

import math

import numpy as np
import pytest

from pipeline.metrics import phase_errors, time_to_hold, within_tolerance


def test_phase_errors_by_hand():
    true = np.array([[3.0, 4.0], [0.0, 0.0], [1.0, 0.0], [0.0, -2.0]])
    est = np.array([[3.0, 4.0], [0.0, 1.0], [4.0, 4.0], [0.0, -2.0]])
    # point errors 0, 1, 5, 0; |true| 5, 0, 1, 2
    out = phase_errors(true, est)
    assert out["rms_error"] == pytest.approx(math.sqrt((0 + 1 + 25 + 0) / 4), rel=1e-15)
    assert out["rms_true_field"] == pytest.approx(math.sqrt((25 + 0 + 1 + 4) / 4), rel=1e-15)
    assert out["rel_rms_error"] == pytest.approx(math.sqrt(26 / 30), rel=1e-15)
    assert out["max_error"] == 5.0
    assert all(isinstance(v, float) for v in out.values())


def test_phase_errors_perfect_estimate():
    true = np.random.default_rng(0).standard_normal((10, 2))
    out = phase_errors(true, true.copy())
    assert out["rms_error"] == 0.0 and out["rel_rms_error"] == 0.0 and out["max_error"] == 0.0


def test_within_tolerance_wraps_angles():
    target, tol = [0.0, 0.0], [0.05, 0.2]
    x = np.array([
        [0.01, 0.1],  # inside
        [2 * np.pi - 0.01, 0.1],  # inside after wrapping θ
        [-2 * np.pi + 0.04, -0.19],  # inside after wrapping
        [4 * np.pi + 0.01, 0.0],  # two turns: inside
        [np.pi, 0.0],  # hanging: outside
        [0.01, 0.25],  # too fast
        [0.06, 0.0],  # too far
        [-0.06, 0.0],  # too far, other side
    ])
    np.testing.assert_array_equal(within_tolerance(x, target, tol, [0]),
                                  [True, True, True, True, False, False, False, False])
    # strict inequality (checked on an unwrapped coordinate, where 0.05 stays exactly 0.05)
    np.testing.assert_array_equal(within_tolerance(np.array([[0.0, 0.2], [0.0, 0.1999]]), target, tol, [0]),
                                  [False, True])
    # without the angle index, 2π − 0.01 is far from 0
    np.testing.assert_array_equal(within_tolerance(x[:2], target, tol, [])[1], False)
    # the caller's array is not modified
    assert x[1, 0] == 2 * np.pi - 0.01


def test_within_tolerance_nonzero_target():
    x = np.array([[np.pi - 0.02, 0.0], [-np.pi + 0.02, 0.0], [np.pi - 0.1, 0.0]])
    np.testing.assert_array_equal(within_tolerance(x, [np.pi, 0.0], [0.05, 0.2], [0]), [True, True, False])


def test_time_to_hold_from_k():
    t = np.arange(8) * 0.05
    inside = np.array([False, True, False, False, True, True, True, True])  # enters at 1, leaves, holds from 4
    assert time_to_hold(t, inside, 0.05) == pytest.approx(4 * 0.05 + 0.05, abs=1e-15)


def test_time_to_hold_never():
    t = np.arange(5) * 0.1
    assert time_to_hold(t, np.array([False] * 5), 0.1) is None
    assert time_to_hold(t, np.array([True, True, True, True, False]), 0.1) is None  # leaves at the end


def test_time_to_hold_from_start():
    t = np.arange(4) * 0.02
    assert time_to_hold(t, np.ones(4, dtype=bool), 0.02) == pytest.approx(0.02, abs=1e-15)


def test_time_to_hold_last_step_only():
    t = np.arange(4) * 0.5
    assert time_to_hold(t, np.array([False, False, False, True]), 0.5) == pytest.approx(2.0, abs=1e-15)
