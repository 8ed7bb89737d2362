"""Clusters of footprints whose prisms overlap or touch (found with a spatial index).

Two prisms belong to one cluster when their 2D footprints intersect or come within
``tol.precision`` of each other AND their [base, top] height intervals overlap or touch
(within ``tol.precision``). Footprints with the same ``building_id`` are kept together too.
Clusters are the connected components of that relation.

Determinism: clusters are ordered by the input index of their first member, members keep the
input order, and cluster ids are ``"c"`` + the zero-padded rank (``c00000``, ``c00001``, ...).
The same input always gives the same clusters with the same ids.
"""
from __future__ import annotations

import numpy as np

from cityseam.core.model import Cluster, Footprint
from cityseam.core.tolerances import Tolerances

__all__ = ["cluster_footprints", "footprint_polygon", "touching_pairs"]


def footprint_polygon(fp: Footprint):
    """The footprint as a shapely Polygon (shell with holes), local frame, metres."""
    import shapely

    return shapely.Polygon(np.asarray(fp.shell, float)[:, :2], [np.asarray(h, float)[:, :2] for h in fp.holes])


def touching_pairs(footprints: list[Footprint], tol: Tolerances) -> np.ndarray:
    """Index pairs (k,2) int64, i < j, of footprints whose prisms overlap or touch (see module doc)."""
    import shapely

    if len(footprints) < 2:
        return np.zeros((0, 2), dtype=np.int64)
    polys = [footprint_polygon(fp) for fp in footprints]
    tree = shapely.STRtree(polys)
    pairs = tree.query(polys, predicate="dwithin", distance=tol.precision)
    i, j = pairs[0], pairs[1]
    keep = i < j
    i, j = i[keep], j[keep]
    base = np.array([fp.base for fp in footprints], dtype=np.float64)
    top = np.array([fp.top for fp in footprints], dtype=np.float64)
    z_touch = np.maximum(base[i], base[j]) <= np.minimum(top[i], top[j]) + tol.precision
    out = np.stack([i[z_touch], j[z_touch]], axis=1).astype(np.int64)
    order = np.lexsort((out[:, 1], out[:, 0]))
    return out[order]


def _find(parent: np.ndarray, a: int) -> int:
    root = a
    while parent[root] != root:
        root = parent[root]
    while parent[a] != root:  # path compression
        parent[a], a = root, parent[a]
    return root


def _join(parent: np.ndarray, a: int, b: int) -> None:
    ra, rb = _find(parent, a), _find(parent, b)
    if ra != rb:
        # the smaller index becomes the root, so roots are the first members
        if ra < rb:
            parent[rb] = ra
        else:
            parent[ra] = rb


def cluster_footprints(footprints: list[Footprint], tol: Tolerances) -> list[Cluster]:
    """Group footprints into clusters of overlapping/touching prisms (and shared building ids).

    Returns clusters in a deterministic order (by first member's input index); an isolated
    footprint is a singleton cluster. Every footprint is in exactly one cluster.
    """
    n = len(footprints)
    parent = np.arange(n, dtype=np.int64)
    for a, b in touching_pairs(footprints, tol):
        _join(parent, int(a), int(b))
    first_of_building: dict[str, int] = {}
    for k, fp in enumerate(footprints):
        if fp.building_id in (None, ""):
            continue
        j = first_of_building.setdefault(str(fp.building_id), k)
        if j != k:
            _join(parent, j, k)
    groups: dict[int, list[int]] = {}
    for k in range(n):
        groups.setdefault(_find(parent, k), []).append(k)
    ordered = sorted(groups.values(), key=lambda g: g[0])
    width = max(5, len(str(max(len(ordered) - 1, 0))))
    return [Cluster(cid=f"c{rank:0{width}d}", footprints=[footprints[k] for k in g])
            for rank, g in enumerate(ordered)]
