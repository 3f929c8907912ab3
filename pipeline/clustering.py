"""Training-set reduction: keep all rows, or one real row per agglomerative cluster."""

from __future__ import annotations

import numpy as np
from scipy.cluster.hierarchy import fcluster, linkage

from pipeline.errors import ConfigError


def reduce_transitions(x: np.ndarray, u: np.ndarray, x_next: np.ndarray, method: str,
                       n_clusters: int | None) -> np.ndarray:
    """Indices of the rows to keep, ascending.

    ``agglomerative``: Ward linkage on the standardised rows [x, u, x_next − x], cut into
    K clusters; each cluster keeps its real row nearest the cluster centroid.
    """
    n = x.shape[0]
    if method == "passthrough":
        return np.arange(n)
    if method != "agglomerative":
        raise ConfigError(f"unknown cluster method '{method}' (passthrough | agglomerative)")
    if n_clusters is None or not 1 <= n_clusters <= n:
        raise ConfigError(f"agglomerative clustering needs 1 <= n_clusters <= {n}, got {n_clusters}")
    z = np.concatenate([x, u, x_next - x], axis=1)
    scale = z.std(0)
    z = (z - z.mean(0)) / np.where(scale > 0, scale, 1.0)
    labels = fcluster(linkage(z, method="ward"), t=n_clusters, criterion="maxclust")
    keep = []
    for label in np.unique(labels):
        members = np.flatnonzero(labels == label)
        centroid = z[members].mean(0)
        keep.append(members[np.argmin(np.linalg.norm(z[members] - centroid, axis=1))])
    return np.sort(np.array(keep))
