"""The sparse GP through the pipeline: config checks, the record, and the stages at toy size
(segway_sparse: collect, cluster, fit, evaluate, report through the real CLI)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from conftest import compose_config, run_cli

from pipeline import config as schema
from pipeline.errors import ArtifactError, ConfigError
from pipeline.gp.sparse import HYPERS
from pipeline.records import GPModel

TINY = ["system.datasets.goals.n=120", "system.datasets.goals.n_clusters=30", "model.restarts=1",
        "model.max_iter=30", "model.sparse_max_iter=5", "model.sparse_exact_check=40",
        "system.closed_loop.duration_s=1.0", "system.closed_loop.models=[gp_sparse,gp,affine]"]


def _args(stage: str, root: Path, *extra: str) -> list[str]:
    return [f"stage={stage}", "system=segway_sparse", f"paths.data={root}/data", f"paths.reports={root}/reports",
            *TINY, *extra]


def test_the_hyperparameter_modes_the_config_offers_are_the_fits():
    assert set(schema.SparseHypers) == set(HYPERS)
    assert schema.ModelConfig().sparse_hypers == "bound"


@pytest.mark.parametrize(("overrides", "message"), [
    (["system.datasets.goals.cluster=passthrough"], "sparse_gp: needs cluster: agglomerative"),
    (["system.datasets.goals.sparse_gp=false"], "gp_sparse needs system.datasets.goals.sparse_gp=true"),
    (["model.mean=affine"], "sparse_gp: needs model.mean: constant"),
    (["model.sparse_max_iter=0"], "model.sparse_max_iter"),
])
def test_config_errors_name_the_key(overrides, message):
    with compose_config(["stage=fit", "system=segway_sparse", *overrides]) as cfg:
        with pytest.raises(ConfigError, match=message):
            schema.check(cfg)


@pytest.fixture(scope="module")
def chain(tmp_path_factory):
    root = tmp_path_factory.mktemp("sparse")
    for stage in ("collect", "cluster", "fit", "evaluate", "report"):
        run_cli(*_args(stage, root), check=True, timeout=600)
    return root


def test_the_fit_writes_a_sparse_gp_on_every_transition(chain):
    from pipeline.records import Transitions

    fit = chain / "data" / "segway_sparse" / "fit"
    sparse, exact = GPModel.read(fit / "goals.gp_sparse.parquet"), GPModel.read(fit / "goals.parquet")
    collected = Transitions.read(chain / "data" / "segway_sparse" / "collect" / "goals.parquet")
    kept = Transitions.read(chain / "data" / "segway_sparse" / "cluster" / "goals.parquet")
    assert len(sparse.s) == len(collected) == 120 and len(exact.s) == len(kept) == 30
    rows = np.asarray(sparse.meta["inducing_index"])
    np.testing.assert_array_equal(sparse.s[rows], exact.s)  # the inducing points are the GP's training points
    meta = sparse.meta["sparse"]
    assert meta["n_inducing"] == 30 and meta["hypers"] == "bound" and meta["exact_check"]["points"] == 40
    # 120 transitions through 30 inducing points of a smooth model: close to the exact GP on all 120
    assert max(meta["exact_check"]["mean_rmse_over_std"]) < 0.05
    posterior = sparse.posterior()
    assert posterior.inputs.shape[0] == 30 and posterior.n_train == 120


def test_the_closed_loop_and_report_carry_the_sparse_gp(chain):
    from pipeline.records import Rollout

    run = Rollout.read(chain / "data" / "segway_sparse" / "evaluate" / "gp_sparse.parquet")
    assert len(run.t) > 0 and np.isfinite(run.one_step_error).all()
    metrics = json.loads((chain / "reports" / "segway_sparse" / "metrics.json").read_text())
    assert metrics["sparse_gp"]["n_train"] == 120 and "gp_sparse" in metrics
    # held out from the exact GP, not from the sparse one (it was fitted on every row)
    assert "gp_held_out_normalised" in metrics["prediction_rms"]
    assert "gp_sparse_held_out_normalised" not in metrics["prediction_rms"]
    # gp_select's held-out mark comes from its record: chosen on the 90 rows clustering left out
    select = GPModel.read(chain / "data" / "segway_sparse" / "fit" / "goals.gp_select.parquet").meta["selection"]
    assert select["n_left_out"] == 90 and select["reason"] == "lowest left-out one-step error"
    assert metrics["prediction_rms"]["gp_select_chosen_on_held_out"] is True
    report = (chain / "reports" / "segway_sparse" / "report.md").read_text()
    assert "## Sparse GP" in report and "`gp_sparse`" in report
    assert report.startswith("# Segway simulation (`segway_sparse`): the paper's Fig. 4 task, 120 transitions")


def test_a_record_with_a_bad_inducing_index_is_refused(chain, tmp_path):
    path = chain / "data" / "segway_sparse" / "fit" / "goals.gp_sparse.parquet"
    record = GPModel.read(path)
    bad = GPModel(record.s, record.y, {**record.meta, "inducing_index": [0, len(record.s)]})
    with pytest.raises(ArtifactError, match="inducing_index"):
        bad.posterior()

