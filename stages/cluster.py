"""cluster: reduce each dataset's transitions to its training set (the artifact keeps source rows).

``passthrough`` keeps every row, ``agglomerative`` one real row per Ward cluster
(pipeline/clustering.py), ``variance`` the rows a pilot GP's posterior variance picks one by one
(pipeline/variance_selection.py; the pilot: a GP fitted on the ``variance_pilot`` rows the
agglomerative clustering keeps, with the fit stage's settings).
"""

from __future__ import annotations

import logging

import numpy as np

from pipeline.clustering import evenly_spaced_rows, reduce_transitions
from pipeline.config import ClusterMethod
from pipeline.errors import ArtifactError
from pipeline.gp.kernel import KernelHypers
from pipeline.gp.training import fit_record
from pipeline.records import Transitions
from pipeline.variance_selection import central_row, greedy_variance_rows
from stages import factories

log = logging.getLogger(__name__)


def run(cfg) -> None:
    catalog = factories.catalog(cfg)
    for name in cfg.system.datasets:
        ds = factories.dataset_config(cfg, name)
        src = catalog.transitions(name, reading=True)
        data = factories.read_transitions(cfg, src)
        x, u, x_next = data.x, data.u, data.x_next
        meta = {**data.meta, "cluster": ds.cluster, "n_source": int(x.shape[0])}
        config = {"cluster": ds.cluster, "n_clusters": ds.n_clusters}
        detail = ""
        if ds.cluster == ClusterMethod.variance:
            if x.shape[0] < max(ds.n_clusters, ds.variance_pilot):
                raise ArtifactError(f"{src}: {x.shape[0]} transitions, fewer than dataset '{name}' selects from "
                                    f"(n_clusters = {ds.n_clusters}, variance_pilot = {ds.variance_pilot})")
            keep, extra = _variance_rows(cfg, name, ds, data)
            meta.update(extra)
            config.update(variance_pilot=ds.variance_pilot, model=factories.plain(cfg.model),
                          gp_inputs=list(ds.gp_inputs), gp_outputs=factories.plain(ds.gp_outputs), seed=cfg.seed)
            detail = (f" (greedy posterior variance of a pilot GP on {ds.variance_pilot} agglomerative rows; "
                      f"relative variance at the choice {extra['relative_variance_at_choice'][1]:.3g} .. "
                      f"{extra['relative_variance_at_choice'][-1]:.3g})" if len(keep) > 1 else "")
        else:
            if ds.cluster == ClusterMethod.agglomerative and x.shape[0] < ds.n_clusters:
                raise ArtifactError(f"{src}: {x.shape[0]} transitions, fewer than dataset '{name}' clusters into "
                                    f"(n_clusters = {ds.n_clusters})")
            keep = reduce_transitions(x, u, x_next, ds.cluster, ds.n_clusters)
        out = catalog.clustered(name)
        Transitions(x[keep], u[keep], x_next[keep], data.source_row[keep], meta).write(out, config=config, inputs=[src])
        log.info(f"cluster: {name}: {ds.cluster} kept {len(keep)} of {x.shape[0]}{detail} -> {out}")


def _variance_rows(cfg, name: str, ds, data) -> tuple[np.ndarray, dict]:
    """The rows ``cluster: variance`` keeps, ascending, and what the artifact's meta records. The
    pilot GP (the fit stage's settings and ``model.mean``, fitted on the rows the agglomerative
    clustering keeps at ``variance_pilot``) scores the candidates, every collected row (at most
    the clustering's row limit, evenly spaced), by pipeline.variance_selection.greedy_variance_rows."""
    factories.pin_threads(cfg.model.threads)
    x, u, x_next = data.x, data.u, data.x_next
    pilot = reduce_transitions(x, u, x_next, ClusterMethod.agglomerative, ds.variance_pilot)
    mean = str(cfg.model.mean)
    record = fit_record(x[pilot], u[pilot], x_next[pilot], factories.coordinates(cfg), list(ds.gp_inputs),
                        factories.plain(ds.gp_outputs), ds.period, factories.fit_settings(cfg, mean, name), name)
    rows = evenly_spaced_rows(x.shape[0])
    s = np.concatenate([x, u], axis=1)[rows][:, record.meta["input_index"]]
    first = central_row(np.concatenate([x, u, x_next - x], axis=1)[rows])
    order, scores = greedy_variance_rows(s, KernelHypers.from_dict(record.meta["hypers"]), ds.n_clusters, first)
    # the meta: the source rows in the order chosen, and each one's relative variance when chosen
    return np.sort(rows[order]), {"variance_pilot": int(ds.variance_pilot),
                                  "chosen_order": data.source_row[rows[order]].tolist(),
                                  "relative_variance_at_choice": scores.tolist()}
