"""Training-set reduction: keep all rows, or one real row per agglomerative cluster.

Ward linkage holds all n(n − 1)/2 pairwise distances (8 bytes each): the 100 000 transitions of
a long log would take 40 GB. Above ``MAX_LINKAGE_ROWS`` rows the linkage therefore runs on
``MAX_LINKAGE_ROWS`` evenly spaced rows (indices round(linspace(0, n − 1, L)): deterministic, and
consecutive log transitions are near-duplicates, so the spread survives); the clustering then
stays near 0.3 GB and a second or two whatever the input.
"""

from __future__ import annotations

import numpy as np
from scipy.cluster.hierarchy import fcluster, linkage

from pipeline.config import ClusterMethod
from pipeline.errors import ConfigError

MAX_LINKAGE_ROWS = 5_000


def evenly_spaced_rows(n: int, max_rows: int = MAX_LINKAGE_ROWS) -> np.ndarray:
    """All n row indices, or above ``max_rows`` the ``max_rows`` indices round(linspace(0, n − 1, L)) (unique)."""
    return np.arange(n) if n <= max_rows else np.unique(np.round(np.linspace(0, n - 1, max_rows)).astype(np.int64))


def standardised(z: np.ndarray) -> np.ndarray:
    """The columns of z (n, d) centred and divided by their standard deviation (constant columns only centred)."""
    scale = z.std(0)
    return (z - z.mean(0)) / np.where(scale > 0, scale, 1.0)


def reduce_transitions(x: np.ndarray, u: np.ndarray, x_next: np.ndarray, method: str,
                       n_clusters: int | None, max_rows: int = MAX_LINKAGE_ROWS) -> np.ndarray:
    """Indices of the rows to keep, ascending.

    ``agglomerative``: Ward linkage on the standardised rows [x, u, x_next − x] (of at most
    ``max_rows`` evenly spaced rows), cut into K clusters; each cluster keeps its real row
    nearest the cluster centroid.
    """
    n = x.shape[0]
    if method == ClusterMethod.passthrough:
        return np.arange(n)
    if method == ClusterMethod.variance:
        raise ConfigError("cluster method 'variance' needs a pilot GP: stages/cluster.py with pipeline.variance_selection")
    if method != ClusterMethod.agglomerative:
        raise ConfigError(f"unknown cluster method '{method}' (passthrough | agglomerative | variance)")
    if n_clusters is None or not 1 <= n_clusters <= min(n, max_rows):
        raise ConfigError(f"agglomerative clustering needs 1 <= n_clusters <= {min(n, max_rows)}, got {n_clusters}")
    rows = evenly_spaced_rows(n, max_rows)
    z = standardised(np.concatenate([x, u, x_next - x], axis=1)[rows])
    labels = fcluster(linkage(z, method="ward"), t=n_clusters, criterion="maxclust")
    keep = []
    for label in np.unique(labels):
        members = np.flatnonzero(labels == label)
        centroid = z[members].mean(0)
        keep.append(rows[members[np.argmin(np.linalg.norm(z[members] - centroid, axis=1))]])
    return np.sort(np.array(keep))
