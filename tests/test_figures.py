"""The shared figure helpers: angle traces without wrap strokes, a line style per MPC model."""

from __future__ import annotations

import numpy as np

from pipeline.figures.common import model_style, without_wraps
from pipeline.systems.base import wrap_angle


def test_a_wrapped_angle_is_broken_at_each_wrap_and_nowhere_else():
    t = np.linspace(0.0, 8.0, 801)
    theta = wrap_angle(-np.pi + 2.0 * t)  # crosses ±π every π s: at t = π and 2π
    tt, aa = without_wraps(t, theta)
    gaps = np.flatnonzero(np.isnan(aa))
    assert len(gaps) == int(np.sum(np.abs(np.diff(theta)) > np.pi)) >= 2
    assert np.isnan(tt[gaps]).all()
    finite = ~np.isnan(aa)
    np.testing.assert_array_equal(aa[finite], theta)  # every sample kept, in order
    assert np.nanmax(np.abs(np.diff(aa))) < 0.1  # no stroke across the plot


def test_a_smooth_trace_is_returned_unchanged():
    t = np.linspace(0.0, 1.0, 11)
    tt, aa = without_wraps(t, 0.3 * t)
    np.testing.assert_array_equal(tt, t)
    np.testing.assert_array_equal(aa, 0.3 * t)


def test_every_model_has_its_own_dash_and_unknown_names_get_none():
    styles = {m: model_style(m) for m in ("gp", "gp_affine", "affine", "true")}
    assert len({(s["color"], s["ls"]) for s in styles.values()}) == 4
    assert model_style("my_model") == {}
    model_style("gp")["lw"] = 0  # a copy: the caller cannot change the shared style
    assert model_style("gp")["lw"] > 0
