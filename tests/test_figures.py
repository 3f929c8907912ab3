"""The shared figure helpers: angle traces without wrap strokes, a line style per MPC model."""

from __future__ import annotations

import numpy as np

from pipeline.figures.common import coinciding, coinciding_text, draw_order, model_style, without_wraps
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


def _run(x, period=0.1):
    """A stand-in for a Rollout: what the figure helpers read of one."""
    from types import SimpleNamespace

    x = np.asarray(x, dtype=np.float64)
    return SimpleNamespace(t=np.arange(len(x)) * period, x_next=x, period=period)


def test_the_widest_line_is_drawn_first_and_unknown_names_keep_their_place():
    order = draw_order(["true", "gp_sparse", "mine", "gp", "gp_tight"])
    assert order[0] == "gp" and order.index("gp_tight") < order.index("gp_sparse") < order.index("true")


def test_identical_and_close_runs_are_named_and_distinct_ones_are_not():
    base = np.column_stack([np.linspace(0, 1, 50), np.linspace(0, 2, 50)])
    runs = {"gp": _run(base), "gp_tight": _run(base.copy()), "gp_affine": _run(base + 0.02),
            "affine": _run(base[::-1] * 3)}
    assert [g for g, _, _ in coinciding(runs)] == [["gp", "gp_tight"]]
    text = coinciding_text(runs)
    assert "gp and gp_tight are identical" in text
    assert "gp_affine" in text and "overlap" in text and "affine" not in text.replace("gp_affine", "")
    assert coinciding_text({"gp": _run(base), "affine": _run(base[::-1] * 3)}) == ""


def test_every_figure_draws_a_model_in_its_own_colour(tmp_path):
    import matplotlib.pyplot as plt
    from matplotlib.colors import to_hex

    from pipeline.figures.offline import error_vs_horizon_figure

    fig = error_vs_horizon_figure({"gp_affine": {1: 0.5, 5: 0.7}, "affine": {1: 0.4, 5: 0.9},
                                   "nominal": {1: 0.6, 5: 1.2}}, "t")
    colours = {line.get_label(): to_hex(line.get_color()) for line in fig.axes[0].get_lines()}
    for name in ("gp_affine", "affine", "nominal"):
        assert colours[name] == to_hex(model_style(name)["color"])
    plt.close(fig)


def test_failed_swing_ups_are_not_plotted_as_a_time(tmp_path):
    import matplotlib.pyplot as plt

    from pipeline.figures import pendulum

    fig = pendulum.seed_figure([1, 2], [2e-4, 3e-4], {"gp": [2.3, 2.4], "affine": [None, None]})
    ax = fig.axes[1]
    ys = np.concatenate([line.get_ydata() for line in ax.get_lines() if line.get_transform() == ax.transData
                         and line.get_marker() in ("o", "x")])
    assert not np.any(ys[np.isfinite(ys)] == 0.0)  # no failure at t = 0
    plt.close(fig)


def test_the_ablation_nudge_is_additive_and_leaves_the_time_panel_on_the_grid(tmp_path):
    import matplotlib.pyplot as plt

    from pipeline.figures import ablations

    rows = [{"n": n, "rate": 0.5, "wilson_95": [0.2, 0.8], "median_time_s": 2.0, "successes": 5, "trials": 10}
            for n in (10, 60)]
    fig = ablations.success_curve_figure({m: rows for m in ("gp", "gp_affine", "affine")}, 0.9, "n", "t")
    rate_ax, time_ax = fig.axes[:2]
    xs = [line.get_xdata() for line in rate_ax.get_lines() if line.get_transform() == rate_ax.transData]
    shifts = {round(float(x[1] - x[0]), 9) for x in xs}
    assert shifts == {50.0}  # the same offset at every x: additive
    starts = sorted({round(float(x[0]), 9) for x in xs})  # (each series: its line and its bars)
    step = 0.008 * 50  # 0.8 % of the grid's span between neighbours, centred on the grid value
    np.testing.assert_allclose(starts, [10 - step, 10.0, 10 + step])
    for line in time_ax.get_lines():
        np.testing.assert_array_equal(line.get_xdata(), [10, 60])
    plt.close(fig)


def test_axis_labels_carry_the_coordinates_units():
    from pipeline.figures.generic import axis_label
    from pipeline.systems.base import Coordinates
    from pipeline.systems.pendulum import Pendulum

    coords = Coordinates(("p", "p_dot", "theta"), ("F",), ("theta",), ("m", "m/s", "rad", "N"))
    assert axis_label(coords, "p") == "p [m]"
    assert axis_label(coords, "p_dot") == "ṗ [m/s]"
    assert axis_label(coords, "theta", wrapped=True) == "wrap(θ) [rad]"
    assert axis_label(coords, "F") == "F [N]"
    assert axis_label(Coordinates(("a",), ("b",)), "a") == "a"  # no units: the symbol alone
    model = Pendulum(mass=1.0, length=1.0, gravity=9.81)
    assert axis_label(model.coordinates, "theta_dot") == "θ̇ [rad/s]"
