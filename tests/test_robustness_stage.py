"""The robustness stage's bookkeeping: every (model, impulse) pushed run once, the held runs at
push_impulse taken from the sweep where it has that impulse, and each output row from its own run."""

from __future__ import annotations

import numpy as np
import pytest

from conftest import compose_config

from stages import robustness


class FakeRun:
    """What push_run returns, marked by its (model, impulse)."""

    def __init__(self, name: str, impulse: float):
        self.name, self.impulse = name, impulse
        self.fell = impulse >= 40.0
        self.stop_reason = f"{name}@{impulse}"
        self.t = np.arange(10) * 0.05
        self.u = np.zeros((10, 2))
        self.written = []

    def write(self, path, **kwargs):
        self.written.append((path, kwargs["meta"]))


@pytest.mark.parametrize(("held", "sweep"), [(30.0, [20.0, 30.0, 40.0]), (25.0, [20.0, 30.0, 30.0])])
def test_each_pushed_run_once_and_every_output_from_its_own_run(tmp_path, monkeypatch, held, sweep):
    runs, tables, made = [], [], {}

    def fake_map(fn, jobs, workers, progress=None):
        out = []
        for _, name, impulse in jobs:
            runs.append((name, impulse))
            roll = made[(name, impulse)] = FakeRun(name, impulse)
            pushes = robustness.PushSchedule([0.1, 0.2], impulse, 0.1)
            pushes.applied = [0.1, 0.2]
            out.append((roll, pushes, 0 if roll.fell else 2))
        return out

    class FakeSweep:
        def __init__(self, rows, meta):
            tables.append(rows)

        def write(self, *args, **kwargs):
            pass

    monkeypatch.setattr(robustness, "forked_map", fake_map)
    monkeypatch.setattr(robustness, "PushSweep", FakeSweep)
    overrides = ["system=segway_hw", f"paths.data={tmp_path}/data", f"system.robustness.push_impulse={held}",
                 f"system.robustness.impulse_sweep=[{','.join(map(str, sweep))}]",
                 "system.robustness.models=[gp,nominal]"]
    with compose_config(overrides) as cfg:
        robustness.run(cfg)
    expected = {(m, i) for i in {held, *sweep} for m in ("gp", "nominal")}
    assert sorted(runs) == sorted(expected)  # once each, the held impulse among them
    (rows,) = tables
    assert [(r["impulse"], r["model"]) for r in rows] == [(i, m) for i in sweep for m in ("gp", "nominal")]
    assert all(r["stop_reason"] == f"{r['model']}@{r['impulse']}" for r in rows)
    assert all(r["fell"] == (r["impulse"] >= 40.0) for r in rows)
    for (name, impulse), roll in made.items():  # the held rollouts: the runs at push_impulse, one per model
        assert [meta["impulse"] for _, meta in roll.written] == ([held] if impulse == held else [])
