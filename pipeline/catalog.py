"""The catalog: where every artifact of one system lives, named once.

``Catalog(data, reports, system)`` maps an artifact's kind and name to its path under
``<data>/<system>/<stage>/`` (and ``<reports>/<system>/`` for reports). Stages ask the catalog
and never build paths; a sweep's or a test's artifacts are another catalog (another root), not
another config. Each path's record type is in pipeline/records.py.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path


@dataclass(frozen=True)
class Catalog:
    data: Path  # the data root (paths.data)
    reports: Path  # the reports root (paths.reports)
    system: str  # system.name
    collect_from: Path | None = None  # read collected transitions from this data root instead

    @classmethod
    def of(cls, cfg) -> "Catalog":
        """The catalog of a composed config (paths.data, paths.reports, system.name, paths.collect_from)."""
        shared = cfg.paths.collect_from
        return cls(Path(cfg.paths.data), Path(cfg.paths.reports), cfg.system.name,
                   Path(shared) if shared else None)

    def at(self, data) -> "Catalog":
        """The same system's catalog under another data root (a sweep job's)."""
        return Catalog(Path(data), self.reports, self.system)

    def stage_dir(self, stage: str) -> Path:
        return self.data / self.system / stage

    # --- records (pipeline/records.py) ---
    def transitions(self, dataset: str, *, reading: bool = False) -> Path:
        """Transitions of ``dataset`` as collected or ingested; a reader honours ``collect_from``."""
        root = self.collect_from if reading and self.collect_from is not None else self.data
        return root / self.system / "collect" / f"{dataset}.parquet"

    def chain_finished(self) -> Path:
        """JSON marker: stage=all's chain finished in this data root (its config hash; ``resume``)."""
        return self.data / self.system / "chain_finished.json"

    def clustered(self, dataset: str) -> Path:
        """Transitions: the training set the models are fitted on."""
        return self.stage_dir("cluster") / f"{dataset}.parquet"

    def gp_model(self, dataset: str) -> Path:
        """GPModel fitted on ``dataset``'s training set."""
        return self.stage_dir("fit") / f"{dataset}.parquet"

    def gp_affine_model(self, dataset: str) -> Path:
        """GPModel with the affine prior mean (model.affine_mean_gp) on the same training set."""
        return self.stage_dir("fit") / f"{dataset}.gp_affine.parquet"

    def gp_select_model(self, dataset: str) -> Path:
        """GPModel: a copy of gp's or gp_affine's record, whichever model.gp_select chose (meta ``selection``)."""
        return self.stage_dir("fit") / f"{dataset}.gp_select.parquet"

    def gp_residual_model(self, dataset: str) -> Path:
        """GPModel of the analytic model's residual (system.residual_gp) on the same training set."""
        return self.stage_dir("fit") / f"{dataset}.gp_residual.parquet"

    def gp_sparse_model(self, dataset: str) -> Path:
        """GPModel of the sparse GP on every transition (the dataset's sparse_gp)."""
        return self.stage_dir("fit") / f"{dataset}.gp_sparse.parquet"

    def affine_model(self, dataset: str) -> Path:
        """AffineModel (least squares) fitted on the same training set as the GP."""
        return self.stage_dir("fit") / f"{dataset}.affine.parquet"

    def derived(self, name: str, model: str = "gp") -> Path:
        """Affine-model grid ``name`` of MPC model ``model`` (derive): ``<name>.parquet`` for the GP,
        ``<name>.<model>.parquet`` for the other learned models."""
        return self.stage_dir("derive") / (f"{name}.parquet" if model == "gp" else f"{name}.{model}.parquet")

    def rollout(self, model: str) -> Path:
        """Rollout of the closed-loop task with the MPC on ``model``."""
        return self.stage_dir("evaluate") / f"{model}.parquet"

    def timing(self, model: str) -> Path:
        """Wall-clock step times of that rollout: kept apart so the rollout's bytes repeat."""
        return self.stage_dir("evaluate_timing") / f"{model}.parquet"

    def pushed_rollout(self, model: str) -> Path:
        """Rollout of the pushed hold (robustness) with the MPC on ``model``."""
        return self.stage_dir("robustness") / f"{model}.parquet"

    def push_sweep(self) -> Path:
        """PushSweep over the impulses (robustness)."""
        return self.stage_dir("robustness") / "sweep.parquet"

    def prediction_errors(self, dataset: str) -> Path:
        """PredictionErrors of ``dataset``'s models on the held-out logs (offline)."""
        return self.stage_dir("offline") / f"{dataset}.parquet"

    # --- other files ---
    def logs_dir(self) -> Path:
        """Where ``stage=twin_logs`` writes the logs it records."""
        return self.data / self.system / "logs"

    def recording(self) -> Path:
        """The rerun recording of the closed loops (not tracked)."""
        return self.stage_dir("recordings") / "closed_loop.rrd"

    def report_dir(self) -> Path:
        return self.reports / self.system
