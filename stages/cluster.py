"""cluster: reduce each dataset's transitions to its training set (the artifact keeps source rows)."""

from __future__ import annotations

from pipeline import artifacts
from pipeline.clustering import reduce_transitions
from pipeline.config import ClusterMethod
from pipeline.errors import ArtifactError
from stages import common


def run(cfg) -> None:
    for name in cfg.system.datasets:
        ds = common.dataset_config(cfg, name)
        src = common.collected(cfg, name, reading=True)
        art = common.read_transitions(cfg, src)
        x, u, x_next = (artifacts.to_numpy(art.frame, c) for c in ("x", "u", "x_next"))
        if ds.cluster == ClusterMethod.agglomerative and x.shape[0] < ds.n_clusters:
            raise ArtifactError(f"{src}: {x.shape[0]} transitions, fewer than dataset '{name}' clusters into "
                                f"(n_clusters = {ds.n_clusters})")
        keep = reduce_transitions(x, u, x_next, ds.cluster, ds.n_clusters)
        rows = art.frame["source_row"].to_numpy()[keep]
        frame = artifacts.transitions_frame(x[keep], u[keep], x_next[keep], rows)
        meta = {**art.meta, "cluster": ds.cluster, "n_source": int(x.shape[0])}
        artifacts.write_artifact(common.clustered(cfg, name), frame, artifacts.TRANSITIONS,
                                 config={"cluster": ds.cluster, "n_clusters": ds.n_clusters},
                                 inputs=[src], meta=meta)
        print(f"cluster: {name}: {ds.cluster} kept {len(keep)} of {x.shape[0]} -> {common.clustered(cfg, name)}")
