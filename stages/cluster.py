"""cluster: reduce each dataset's transitions to its training set (the artifact keeps source rows)."""

from __future__ import annotations

import logging

from pipeline.clustering import reduce_transitions
from pipeline.config import ClusterMethod
from pipeline.errors import ArtifactError
from pipeline.records import Transitions
from stages import factories

log = logging.getLogger(__name__)


def run(cfg) -> None:
    catalog = factories.catalog(cfg)
    for name in cfg.system.datasets:
        ds = factories.dataset_config(cfg, name)
        src = catalog.transitions(name, reading=True)
        data = factories.read_transitions(cfg, src)
        x, u, x_next = data.x, data.u, data.x_next
        if ds.cluster == ClusterMethod.agglomerative and x.shape[0] < ds.n_clusters:
            raise ArtifactError(f"{src}: {x.shape[0]} transitions, fewer than dataset '{name}' clusters into "
                                f"(n_clusters = {ds.n_clusters})")
        keep = reduce_transitions(x, u, x_next, ds.cluster, ds.n_clusters)
        meta = {**data.meta, "cluster": ds.cluster, "n_source": int(x.shape[0])}
        out = catalog.clustered(name)
        Transitions(x[keep], u[keep], x_next[keep], data.source_row[keep], meta).write(
            out, config={"cluster": ds.cluster, "n_clusters": ds.n_clusters}, inputs=[src])
        log.info(f"cluster: {name}: {ds.cluster} kept {len(keep)} of {x.shape[0]} -> {out}")
