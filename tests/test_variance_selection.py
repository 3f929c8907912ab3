"""Training rows by a pilot GP's posterior variance (pipeline/variance_selection.py, cluster: variance):
the greedy rule against the posterior variance computed from scratch, and the cluster stage's record."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from conftest import compose_config, random_hypers, run_main

from pipeline.gp.kernel import kernel_matrix
from pipeline.variance_selection import central_row, greedy_variance_rows


def _relative_variance_from_scratch(h, s, chosen):
    """Σ_o σ_o²(s | S)/σ_f,o² by one solve of K(S, S) + σ_n² I per output (no incremental factor)."""
    st = torch.as_tensor(s)
    total = np.zeros(len(s))
    for o in range(h.n_out):
        with torch.no_grad():
            K = kernel_matrix(h, st, st)[o].numpy()
        prior = float(h.outputscale[o])
        if chosen:
            K_SS = K[np.ix_(chosen, chosen)] + float(h.noise[o]) * np.eye(len(chosen))
            k_S = K[chosen]
            var = prior - np.einsum("sn,sn->n", k_S, np.linalg.solve(K_SS, k_S))
        else:
            var = np.full(len(s), prior)
        total += var / prior
    return total


@pytest.mark.parametrize("seed", [0, 1])
def test_each_row_is_the_most_uncertain_given_the_rows_before_it(seed):
    """At every step the chosen row maximises the relative posterior variance (from scratch)
    among the rows not yet chosen, and its recorded score is that variance."""
    rng = np.random.default_rng(seed)
    s = np.column_stack([rng.uniform(-np.pi, np.pi, 80), rng.normal(0, 1, (80, 2))])
    h = random_hypers(rng, 3, [0], [1, 2])
    order, scores = greedy_variance_rows(s, h, 12, first=5)
    assert order[0] == 5 and len(set(order.tolist())) == 12
    for step in range(12):
        v = _relative_variance_from_scratch(h, s, order[:step].tolist())
        np.testing.assert_allclose(scores[step], v[order[step]], rtol=1e-9)
        if step:
            v[order[:step]] = -np.inf
            assert v[order[step]] >= v.max() - 1e-9 * abs(v.max())
    assert scores[0] == pytest.approx(3.0)  # n_out: the prior, before any row is chosen
    assert np.all(np.diff(scores[1:]) <= 1e-12)  # conditioning on more rows never raises the best variance


def test_the_first_row_is_the_central_one_and_the_choice_is_deterministic():
    rng = np.random.default_rng(3)
    z = rng.normal(0, [1.0, 10.0, 0.1], (50, 3))
    z[17] = z.mean(0)
    assert central_row(z) == 17
    h = random_hypers(rng, 2, [], [0, 1, 2])
    a, b = greedy_variance_rows(z, h, 10, 17), greedy_variance_rows(z, h, 10, 17)
    np.testing.assert_array_equal(a[0], b[0])
    with pytest.raises(ValueError, match="k = 51"):
        greedy_variance_rows(z, h, 51, 0)


def test_a_far_away_row_is_taken_before_a_duplicate():
    """A near-copy of a chosen row adds almost nothing; a row far from every other adds a full prior."""
    rng = np.random.default_rng(4)
    s = rng.normal(0, 1, (30, 2))
    s[1] = s[0] + 1e-6
    s[2] = [40.0, 40.0]
    h = random_hypers(rng, 1, [], [0, 1])
    order, scores = greedy_variance_rows(s, h, 3, 0)
    assert order[1] == 2 and scores[1] == pytest.approx(1.0, abs=1e-9)
    assert 1 not in order.tolist()


def test_the_cluster_stage_keeps_the_rows_the_pilot_gp_chooses(tmp_path):
    """cluster: variance through the entry point on a small segway collection: K rows, their source
    rows and choice recorded, the pilot on the agglomerative rows; the same bytes a second time."""
    from pipeline.records import Transitions

    over = ["system=segway_sim", f"paths.data={tmp_path}/data", "system.datasets.goals.n=150",
            "system.datasets.goals.cluster=variance", "system.datasets.goals.n_clusters=8",
            "system.datasets.goals.variance_pilot=20", "model.restarts=1", "model.max_iter=20"]
    assert run_main("stage=collect", *over).code == 0
    outs = []
    for attempt in range(2):
        result = run_main("stage=cluster", *over)
        assert result.code == 0, result.stderr[-2000:]
        path = tmp_path / "data" / "segway_sim" / "cluster" / "goals.parquet"
        outs.append(path.read_bytes())
    assert outs[0] == outs[1]
    kept = Transitions.read(path)
    meta = kept.meta
    assert len(kept.x) == 8 and meta["cluster"] == "variance" and meta["variance_pilot"] == 20
    assert sorted(meta["chosen_order"]) == kept.source_row.tolist()
    collected = Transitions.read(tmp_path / "data" / "segway_sim" / "collect" / "goals.parquet")
    np.testing.assert_array_equal(kept.x, collected.x[kept.source_row])
    assert meta["relative_variance_at_choice"][0] == pytest.approx(5.0)  # five learned outputs, prior


@pytest.mark.parametrize(("overrides", "message"), [
    (["system.datasets.goals.n_clusters=null"], "n_clusters"),
    (["system.datasets.goals.variance_pilot=5000"], "variance_pilot"),
    (["system.datasets.goals.variance_pilot=0"], "variance_pilot"),
])
def test_config_errors_name_the_key(overrides, message):
    from pipeline import config as schema
    from pipeline.errors import ConfigError

    with compose_config(["stage=cluster", "system=segway_sim", "system.datasets.goals.cluster=variance", *overrides]) as cfg:
        with pytest.raises(ConfigError, match=message):
            schema.check(cfg)
