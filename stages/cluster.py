"""cluster: reduce each dataset's transitions to its training set (the artifact keeps source rows)."""

from __future__ import annotations

from pipeline import artifacts
from pipeline.clustering import reduce_transitions
from stages import common


def run(cfg) -> None:
    for name in cfg.system.datasets:
        ds = common.dataset_config(cfg, name)
        src = common.collected(cfg, name, reading=True)
        art = artifacts.read_artifact(src, artifacts.TRANSITIONS)
        x, u, x_next = (artifacts.to_numpy(art.frame, c) for c in ("x", "u", "x_next"))
        keep = reduce_transitions(x, u, x_next, ds.cluster, ds.n_clusters)
        rows = art.frame["source_row"].to_numpy()[keep]
        frame = artifacts.transitions_frame(x[keep], u[keep], x_next[keep], rows)
        meta = {**art.meta, "cluster": ds.cluster, "n_source": int(x.shape[0])}
        artifacts.write_artifact(common.clustered(cfg, name), frame, artifacts.TRANSITIONS,
                                 config={"cluster": ds.cluster, "n_clusters": ds.n_clusters},
                                 inputs=[src], meta=meta)
        print(f"cluster: {name}: {ds.cluster} kept {len(keep)} of {x.shape[0]} -> {common.clustered(cfg, name)}")
