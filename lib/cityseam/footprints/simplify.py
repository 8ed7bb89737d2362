"""Outline simplification: vertices that move an outline by less than a tolerance are dropped.

Municipal footprints digitise round and bent facades with vertices 0.1-0.5 m apart. Every footprint
edge becomes a wall panel, and a wall panel w wide and H high can only be meshed with good triangles
about w in size: a 0.2 m panel of a 20 m facade takes ~200 triangles, and the CFD cells next to it are
as small. On a city of such outlines most of the surface's triangles end up on those walls (what it
saves on Boston is in bench/README.md).

So, with ``[footprints] simplify`` = d (m, default 0.1; 0 turns it off), each ring (outer ring and
holes) is simplified by Douglas-Peucker with tolerance d (GEOS): every dropped vertex lies within d
of the new edge that replaces it, so the outline moves by at most about d, and no vertex is added or
moved. Corners and steps deeper than d stay. Vertices next to other footprints stay where they are:
a vertex is kept when one of its two edges comes within ``clearance`` of another footprint (the
other parts of the same building included), where clearance = 2 d + snap_gap. So walls that two
footprints share, and the places where they nearly touch, are unchanged, and the gap and wedge
repairs that follow (:mod:`cityseam.footprints.gaps`, :mod:`cityseam.footprints.wedges`) see the same contacts. A ring
with no vertex kept that way is split into two chains at its lowest-left vertex and the vertex
farthest from it. A footprint keeps its original rings when the simplified polygon would be invalid,
when a ring would have fewer than 3 vertices, an area below min_area or the other orientation, or
when it would have a corner sharper than 30 deg and than every corner it had (the angle at a corner
caps the quality of the triangles in it).

Each simplified footprint's feature gets the repair reason ``outline simplified`` with the number
of vertices dropped.

Units: metres, local frame. Rings: (n,2) float64, open (first vertex not repeated).
"""
from __future__ import annotations

import numpy as np

from cityseam.core.geometry import ring_area, ring_table, vertex_angles_deg
from cityseam.core.model import Footprint
from cityseam.core.tolerances import Tolerances

R_SIMPLIFIED = "outline simplified"
SHARP_DEG = 30.0  # a simplified outline may not have a corner sharper than this and than every old one


def simplify_outlines(footprints: list[Footprint], records: dict, tolerance: float, clearance: float,
                      tol: Tolerances) -> list[Footprint]:
    """Footprints with their outlines simplified (see the module doc).

    tolerance: the Douglas-Peucker distance d (m); clearance: vertices whose edges come this close
    (m) to another footprint are kept. records: {fid: FeatureRecord}; each simplified footprint's
    feature gets a repair reason. Returns a new list (simplified footprints are new objects, the
    others the same).
    """
    import shapely

    out = list(footprints)
    if tolerance <= 0 or not out:
        return out
    rings = [[f.shell] + list(f.holes) for f in out]
    flat = [r for rs in rings for r in rs]
    owner = np.repeat(np.arange(len(out)), [len(rs) for rs in rings])
    lens = np.array([len(r) for r in flat])
    kept = _near_others(out, flat, owner, lens, clearance)
    chains, where = _chains(flat, lens, kept)
    if not chains:
        return out
    simple = shapely.simplify(shapely.linestrings(np.concatenate(chains), indices=np.repeat(
        np.arange(len(chains)), [len(c) for c in chains])), tolerance, preserve_topology=False)
    xy, line = shapely.get_coordinates(simple, return_index=True)
    keep = [np.ones(n, bool) for n in lens]
    for (r, idx), c, s in zip(where, chains, np.split(xy, np.cumsum(np.bincount(line, minlength=len(chains)))[:-1])):
        _mark(keep[r], idx, c, s)
    dropped: dict[str, int] = {}
    start = np.concatenate([[0], np.cumsum([len(rs) for rs in rings])])
    for k, f in enumerate(out):
        ks = keep[start[k]:start[k + 1]]
        if all(m.all() for m in ks):
            continue
        new = [r[m] for r, m in zip(rings[k], ks)]
        areas = [ring_area(r) if len(r) >= 3 else 0.0 for r in new]
        if any(abs(a) < tol.min_area or (a > 0) != (ring_area(b) > 0) for a, b in zip(areas, rings[k])):
            continue  # a ring too small, or flipped
        if _sharper(new, rings[k]) or not shapely.Polygon(new[0], new[1:]).is_valid:
            continue
        out[k] = Footprint(fid=f.fid, building_id=f.building_id, shell=new[0], holes=new[1:], base=f.base,
                           top=f.top, part=f.part)
        dropped[f.fid] = dropped.get(f.fid, 0) + int(sum((~m).sum() for m in ks))
    for fid, n in dropped.items():
        records[fid].repair(f"{R_SIMPLIFIED}: {n} vertex(es) within {tolerance:g} m of the new outline dropped")
    return out


def _sharper(new: list[np.ndarray], old: list[np.ndarray]) -> bool:
    """True when the new rings have a corner sharper than SHARP_DEG and than every corner of the old
    ones (dropping the vertices next to a corner can sharpen it, and a sharp corner caps the Qt of
    the triangles in it)."""
    a_new = min(float(vertex_angles_deg(r).min()) for r in new)
    return a_new < SHARP_DEG and a_new < min(float(vertex_angles_deg(r).min()) for r in old) - 1e-9


def _near_others(footprints, flat, owner, lens, clearance) -> list[np.ndarray]:
    """Per ring, (n,) bool: the vertices with an edge within ``clearance`` of another footprint."""
    import shapely

    pts, ring, _, nxt, prev = ring_table(flat)
    edges = shapely.linestrings(np.stack([pts, pts[nxt]], axis=1))  # each vertex's edge to the next
    edge_owner = owner[ring]
    polys = [shapely.Polygon(f.shell, f.holes) for f in footprints]
    near = np.zeros(len(pts), bool)
    if len(polys) > 1:
        e, p = shapely.STRtree(polys).query(edges, predicate="dwithin", distance=clearance)
        near[e[edge_owner[e] != p]] = True
    kept = near | near[prev]  # an edge near another footprint keeps both its ends
    return np.split(kept, np.cumsum(lens)[:-1])


def _chains(flat, lens, kept) -> tuple[list[np.ndarray], list[tuple[int, np.ndarray]]]:
    """The runs of each ring between kept vertices (ends included) that have free vertices inside:
    their coordinates (m,2) and (ring, vertex indices (m,))."""
    chains, where = [], []
    for r, (ring, n, fixed) in enumerate(zip(flat, lens, kept)):
        if fixed.all() or n < 4:
            continue
        anchors = np.flatnonzero(fixed)
        if len(anchors) == 0:  # the lowest-left vertex and the one farthest from it
            a = int(np.lexsort((ring[:, 1], ring[:, 0]))[0])
            b = int(np.argmax(((ring - ring[a]) ** 2).sum(axis=1)))
            anchors = np.sort([a, b])
        elif len(anchors) == 1:
            anchors = np.array([anchors[0], (anchors[0] + n // 2) % n])
            anchors.sort()
        for a, b in zip(anchors.tolist(), anchors[1:].tolist() + [int(anchors[0]) + n]):
            if b - a < 2:
                continue
            idx = np.arange(a, b + 1) % n
            chains.append(ring[idx])
            where.append((r, idx))
    return chains, where


def _mark(keep: np.ndarray, idx: np.ndarray, xy: np.ndarray, simple: np.ndarray) -> None:
    """Clear keep[idx[i]] for the chain's vertices xy (m,2) that are not in its simplified copy
    (a subsequence of xy, first and last vertex included)."""
    j = 0
    for i in range(len(idx)):
        if j < len(simple) and xy[i, 0] == simple[j, 0] and xy[i, 1] == simple[j, 1]:
            j += 1
        else:
            keep[idx[i]] = False
