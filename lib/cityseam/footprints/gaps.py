"""Hairline gaps: ground-standing footprints closer than a snap distance are snapped together.

Two buildings a millimetre apart (two OSM outlines drawn side by side, Cape Town: 1.4 mm) leave a
strip of terrain no mesher can fill with good triangles and no CFD mesh can resolve; the stitch
would have to leave them out. So every vertex of a ground-standing footprint that lies within
``snap`` (m) of another ground-standing footprint, outside it, is moved onto that
footprint's boundary and half the snap distance beyond (into it; 3 grid steps where the neighbour is
thinner), so the two overlap well and the union walk joins them. A vertex of the *taller* of the two
with an edge along the neighbour's boundary (its other end within ``snap`` of it too) goes onto the
boundary exactly instead, and that point is added to the neighbour's outline (so both share it):
pushed in, it would leave a needle of the lower roof along its wall. Likewise such a vertex of a
taller footprint *inside* a lower one, within ``snap`` of its boundary, is moved out onto it: the
strip of lower roof between them is a hairline gap at roof level. (A lone corner is pushed in as
before: touching at a point would be a non-manifold vertex.) A vertex whose nearest point of the
neighbour lies on its own outline (a wall the two share), reached across its own footprint, is no
gap and does not move; but where that makes the taller one's tip along the shared wall sharper
than ``tip_angle`` (a roof needle), the tip is cut off: the vertex goes onto the wall (shared) and
the tip's vertex is dropped. The closest approach of two disjoint polygons is always at a vertex of one of them, so
moving such vertices closes every gap narrower than ``snap``. Of a pair, the lower footprint's
vertices move (its corners then end under the taller one's roof, adding no roof step), or the
other's where only those are close; a second round moves the other's where a gap is still left.
A move that would make the polygon invalid, flip a ring's orientation, or change its area by more
than the gap's sliver, is not made. Each moved footprint's record says ``snapped to a neighbour``
with the feature, the gap and the place.

Units: metres, local frame.
"""
from __future__ import annotations

import math

import numpy as np

from cityseam.core.geometry import angle_between, ring_area
from cityseam.core.model import Footprint
from cityseam.core.tolerances import Tolerances

R_SNAP = "snapped to a neighbour"


def close_hairline_gaps(footprints: list[Footprint], records: dict, snap: float,
                        tol: Tolerances, tip_angle: float = 0.0) -> list[Footprint]:
    """Footprints with gaps narrower than ``snap`` closed (see the module doc).

    records: {fid: FeatureRecord}; each moved footprint's feature gets a repair reason.
    Returns a new list (the footprints that moved are new objects; the others are the same).
    """
    import shapely

    out = list(footprints)
    if snap <= 0 or len(out) < 2:
        return out
    ground = [i for i, f in enumerate(out) if f.base <= tol.precision]
    if len(ground) < 2:
        return out
    polys = np.array([shapely.Polygon(out[i].shell, out[i].holes) for i in ground])
    active = None  # round 1: every footprint; then those next to what moved
    for _ in range(3):  # a second round closes what the first left (the other side's corners)
        moved = _snap_round(out, ground, polys, active, records, snap, tol, tip_angle)
        if not moved:
            break
        active = moved
    return out


def _snap_round(out: list[Footprint], ground: list[int], polys: np.ndarray, active, records: dict,
                snap: float, tol: Tolerances, tip_angle: float = 0.0) -> set:
    """One round, changing ``out`` and ``polys`` in place. active: ground indices whose vertices
    (and whose neighbours' vertices) are looked at, None for all. Returns the footprints that
    moved with their partners (ground indices)."""
    found = _close_vertices(out, ground, polys, active, snap, tol)
    if found is None:
        return set()
    near, within, tops = found
    # how far beyond the neighbour's boundary a vertex goes: half the snap distance, so that the
    # neighbour's wall is crossed at two points well apart (3 grid steps gave crossings a few mm
    # apart, which the stitch could only merge into a pinch or leave out as a slot); 3 grid steps
    # where the neighbour is too thin for that
    deep, push = max(3.0 * tol.precision, 0.5 * snap), 3.0 * tol.precision
    changed: set = set()
    inserts: list = []  # (o, point, fid of k): points to add to o's outline (k's moved vertices)
    for k, others in sorted(_movers(near, within, tops).items()):
        f = out[ground[k]]
        rings, moved, drop, tips, shared = _vertex_moves(out, ground, polys, k, others, near, within, tops, snap,
                                                         deep, push, tol, tip_angle)
        if not moved:
            continue
        if not _commit_moves(out, ground, polys, k, rings, drop, snap, deep, tol):
            continue
        changed |= {k, *others}
        inserts += [(o, pt, f.fid) for o, pt in shared]
        if f.fid in records:
            _record_moves(records[f.fid], moved, tips)
    _insert_shared(out, ground, polys, inserts, records, tol)
    return changed


def _close_vertices(out: list[Footprint], ground: list[int], polys: np.ndarray, active, snap: float,
                    tol: Tolerances):
    """The vertices within ``snap`` of another ground footprint, per ordered pair (k, o) of ground indices.

    Returns None when there are none, else (near, within, tops): near[(k, o)] lists k's vertices
    (ring, index, gap m) within snap of o, outside it; within[(k, o)] those inside a lower o within
    snap of its outline; tops (G,) the ground footprints' tops (m).
    """
    import shapely

    if active is not None:  # the movers and the footprints within snap of them
        near_k, near_o = shapely.STRtree(polys).query(polys[sorted(active)], predicate="dwithin", distance=snap)
        look = sorted(set(np.asarray(sorted(active))[near_k].tolist()) | set(near_o.tolist()))
    else:
        look = range(len(ground))
    # every ring vertex of the ground footprints: (footprint, ring, index) and its point
    vk, vr, vi, pts = [], [], [], []
    for k in look:
        f = out[ground[k]]
        for r, ring in enumerate([f.shell, *f.holes]):
            vk.append(np.full(len(ring), k))
            vr.append(np.full(len(ring), r))
            vi.append(np.arange(len(ring)))
            pts.append(ring)
    vk, vr, vi = np.concatenate(vk), np.concatenate(vr), np.concatenate(vi)
    points = shapely.points(np.concatenate(pts))
    # vertices within snap of another footprint, outside it: one query for all of them (pairs that
    # touch or overlap elsewhere count too: a corner a few mm off the other's outline still leaves a
    # slot of terrain next to the contact)
    p_idx, o_idx = shapely.STRtree(polys).query(points, predicate="dwithin", distance=snap)
    other = o_idx != vk[p_idx]
    p_idx, o_idx = p_idx[other], o_idx[other]
    if not len(p_idx):
        return None
    dist = shapely.distance(points[p_idx], polys[o_idx])
    tops = np.array([out[i].top for i in ground])
    # a vertex inside a lower neighbour, within snap of its outline: the strip of the neighbour's roof
    # between them (Boston c00001: 13 mm wide, tapering along a 9 m wall) is a roof-level hairline gap
    inside = (dist == 0) & (tops[vk[p_idx]] > tops[o_idx] + tol.precision)
    with np.errstate(invalid="ignore"):  # a degenerate neighbour's empty boundary gives NaN: never "close"
        dist[inside] = shapely.distance(points[p_idx[inside]], shapely.boundary(polys[o_idx[inside]]))
    close = (dist > 0) & (dist < snap)
    p_idx, o_idx, dist, inside = p_idx[close], o_idx[close], dist[close], inside[close]
    # per ordered pair (k, o): k's vertices within snap of o (not touching it), outside it, and
    # those inside it (k taller)
    near: dict = {}
    within: dict = {}
    for p, o, g, ins in zip(p_idx.tolist(), o_idx.tolist(), dist.tolist(), inside.tolist()):
        (within if ins else near).setdefault((int(vk[p]), o), []).append((int(vr[p]), int(vi[p]), g))
    return near, within, tops


def _movers(near: dict, within: dict, tops: np.ndarray) -> dict:
    """{k: [o, ...]}: the footprints whose vertices move, towards which neighbours.

    One side moves per pair: the lower one (its moved corners end under the taller one's roof),
    unless only the other has corners that close; ties go to the first. A vertex inside a lower
    neighbour always moves (out onto the neighbour's outline).
    """
    movers: dict = {}
    for (k, o) in near:
        if (o, k) in near and (tops[o], o) < (tops[k], k):
            continue
        movers.setdefault(k, []).append(o)
    for (k, o) in within:
        if o not in movers.get(k, []):
            movers.setdefault(k, []).append(o)
    return movers


def _vertex_moves(out: list[Footprint], ground: list[int], polys: np.ndarray, k: int, others: list, near: dict,
                  within: dict, tops: np.ndarray, snap: float, deep: float, push: float, tol: Tolerances,
                  tip_angle: float):
    """Where footprint k's close vertices go: (rings, moved, drop, tips, shared).

    rings: k's rings (copies) with the vertices moved; moved: (other fid, gap, x, y) per moved
    vertex; drop: (ring, index) of sharp tips cut off; tips: (other fid, angle deg, x, y) of those
    tips; shared: (o, point) of k's vertices put on o's outline exactly.
    """
    import shapely

    f = out[ground[k]]
    rings = [f.shell.copy(), *[h.copy() for h in f.holes]]
    moved = []  # (other fid, gap, x, y)
    drop: set = set()  # (ring, index) of sharp tips cut off
    tips = []  # (other fid, angle deg, x, y) of those tips
    shared = []  # (o, point) of this footprint's vertices put on o's outline
    orig = [f.shell, *f.holes]
    for o in others:
        for r, v, g in near.get((k, o), []) + within.get((k, o), []):
            p = rings[r][v].copy()
            ring = orig[r]
            # along o's outline: an edge from this vertex ends within snap of it too (else it is a
            # corner poking into o or towards it, which overlaps o instead of touching it at a point)
            along = min(shapely.distance(shapely.points(ring[[v - 1, (v + 1) % len(ring)]]),
                                         polys[o].boundary)) < snap
            if (k, o) in within and (r, v, g) in within[(k, o)] and not along:
                continue  # a corner a few mm inside o: left to the union (it overlaps)
            line = shapely.shortest_line(shapely.Point(p), polys[o].boundary)
            q = np.asarray(shapely.get_coordinates(line)[1])
            step = q - p
            L = float(np.hypot(*step))
            if L <= 0:
                continue
            tip = _own_tip(ring, v, q, polys[o], tol)
            if tip is not None and polys[k].contains(shapely.Point(0.5 * (p + q))):
                # o is nearest at a point of this footprint's own outline, on the edge beyond
                # this vertex's neighbour (a tip along a wall the two share), and the way there
                # runs through this footprint, not across terrain: no gap here
                # (Boston 269: a corner 47 mm from its wall shared with 10218, across its own 20 deg
                # tip; put onto that wall, the tip became a spike under a grid step wide, which
                # gave a degenerate roof triangle). But a tip sharper than tip_angle (Boston 253
                # along 2897: 1.06 deg, 24 mm wide at this vertex, 1.3 m long) is a roof needle
                # whatever the mesher does: it is cut off, this vertex going onto o's outline
                # (shared) and the tip's vertex dropped
                if tops[k] <= tops[o] + tol.precision or tip_angle <= 0 or tip_at(ring, tip)[0] >= tip_angle:
                    continue
                to = tol.snap(q)
                shared.append((o, to))
                drop.add((r, tip))
                tips.append((out[ground[o]].fid, *tip_at(ring, tip)))
                rings[r][v] = to
                moved.append((out[ground[o]].fid, g, float(p[0]), float(p[1])))
                continue
            if tops[k] > tops[o] + tol.precision and along:
                # the taller one's vertex goes onto the lower one's outline, exactly (the point is
                # added to that outline too): pushed into the lower one it would stand on its roof,
                # with step walls a few cm wide to the two crossings of its edges with the lower
                # one's wall (Boston: 25 mm wide and 14 m high, Qt 0.02), and with its edges along
                # the lower one's wall, a needle of roof between them (Boston c01192, Qt 0.0000)
                to = tol.snap(q)
                shared.append((o, to))
            else:
                to = tol.snap(q + step / L * deep)
                if not polys[o].covers(shapely.Point(to)):
                    to = tol.snap(q + step / L * push)
            rings[r][v] = to
            moved.append((out[ground[o]].fid, g, float(p[0]), float(p[1])))
    return rings, moved, drop, tips, shared


def _commit_moves(out: list[Footprint], ground: list[int], polys: np.ndarray, k: int, rings: list, drop: set,
                  snap: float, deep: float, tol: Tolerances) -> bool:
    """Put footprint k's moved rings in ``out`` and ``polys`` (the sharp tips in ``drop`` removed) if the
    move is acceptable; returns whether it was."""
    import shapely

    f = out[ground[k]]
    for r in {r for r, _ in drop}:
        rings[r] = np.delete(rings[r], sorted(i for rr, i in drop if rr == r), axis=0)
    if any(len(ring) < 3 for ring in rings):
        return False
    new = shapely.Polygon(rings[0], rings[1:])
    old = polys[k]
    # the move may only add the sliver between the two (at most snap + deep wide along the moved
    # edges) and must keep the polygon valid and its rings' orientation (CCW shell, CW holes)
    limit = (snap + 2 * deep) * float(old.length)
    if not new.is_valid or abs(new.area - old.area) > limit or new.area <= tol.min_area:
        return False
    if ring_area(rings[0]) <= 0 or any(ring_area(h) >= 0 for h in rings[1:]):
        return False
    polys[k] = new
    out[ground[k]] = Footprint(fid=f.fid, building_id=f.building_id, shell=rings[0], holes=rings[1:],
                               base=f.base, top=f.top, part=f.part)
    return True


def _record_moves(rec, moved: list, tips: list) -> None:
    """The repair reasons of a moved footprint: per neighbour, the vertices moved and the nearest gap; the tips cut."""
    byo: dict = {}
    for ofid, g, x, y in moved:
        byo.setdefault(ofid, []).append((g, x, y))
    for ofid, items in byo.items():
        g, x, y = min(items)
        rec.repair(f"{R_SNAP}: {len(items)} vertex(es) moved onto feature {ofid}, which was "
                   f"{g * 1000:.1f} mm away at ({x:.3f}, {y:.3f}) (local frame)")
    for ofid, deg, x, y in tips:
        rec.repair(f"{R_SNAP}: its {deg:.2f} deg tip along feature {ofid}'s outline at "
                   f"({x:.3f}, {y:.3f}) (local frame) cut off (a roof needle)")


def tip_at(ring: np.ndarray, u: int) -> tuple:
    """(interior angle deg, x, y) of vertex u of ring."""
    n = len(ring)
    angle = angle_between(ring[(u - 1) % n] - ring[u], ring[(u + 1) % n] - ring[u])
    return math.degrees(angle), float(ring[u][0]), float(ring[u][1])


def _own_tip(ring: np.ndarray, v: int, q: np.ndarray, other, tol: Tolerances):
    """The neighbour u of vertex v of ``ring`` that lies on ``other``'s outline (within 1.5 grid
    steps) and whose other edge passes within 1.5 grid steps of q (the point of ``other`` nearest to
    v): v then faces ``other`` across the ring's own tip at u along a wall the two share. Else None
    (a courtyard's vertex cm off a building inside it, whose edges cross its own near q, is a gap)."""
    import shapely

    n = len(ring)
    h = 1.5 * tol.precision
    for u, w in (((v - 1) % n, (v - 2) % n), ((v + 1) % n, (v + 2) % n)):
        if other.boundary.distance(shapely.Point(ring[u])) > h:
            continue
        a, b = ring[u], ring[w]
        ab = b - a
        t = min(1.0, max(0.0, float((q - a) @ ab) / max(float(ab @ ab), 1e-300)))
        if float(np.hypot(*(a + t * ab - q))) <= h:
            return u
    return None


def _insert_shared(out: list[Footprint], ground: list[int], polys: np.ndarray, inserts: list, records: dict,
                   tol: Tolerances) -> None:
    """Add the points a taller neighbour's vertices were put on to the outlines they lie on (within a
    grid step of an edge, after the snap to the grid), so that the two share the vertex exactly and
    the union has no sliver between the neighbour's edge and the snapped point. inserts: (ground index
    o, point (2,), fid of the neighbour that moved)."""
    import shapely

    by: dict = {}
    for o, pt, fid in inserts:
        by.setdefault(o, []).append((pt, fid))
    for o, items in sorted(by.items()):
        f = out[ground[o]]
        rings = [f.shell.copy(), *[h.copy() for h in f.holes]]
        added: dict = {}
        for pt, fid in items:
            best = None
            for r, ring in enumerate(rings):
                if np.any(np.all(ring == pt, axis=1)):
                    best = None
                    break
                a, b = ring, np.roll(ring, -1, axis=0)
                ab = b - a
                t = np.clip(np.einsum("ij,ij->i", pt - a, ab) / np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-300), 0, 1)
                d = np.hypot(*(a + t[:, None] * ab - pt).T)
                e = int(np.argmin(d))
                if d[e] <= 1.5 * tol.precision and 0 < t[e] < 1 and (best is None or d[e] < best[0]):
                    best = (float(d[e]), r, e)
            else:
                if best is not None:
                    _, r, e = best
                    rings[r] = np.insert(rings[r], e + 1, pt, axis=0)
                    added[fid] = added.get(fid, 0) + 1
        if not added:
            continue
        new = shapely.Polygon(rings[0], rings[1:])
        if not new.is_valid or ring_area(rings[0]) <= 0 or any(ring_area(h) >= 0 for h in rings[1:]):
            continue
        polys[o] = new
        out[ground[o]] = Footprint(fid=f.fid, building_id=f.building_id, shell=rings[0], holes=rings[1:],
                                   base=f.base, top=f.top, part=f.part)
        if f.fid in records:
            for fid, n in added.items():
                records[f.fid].repair(f"{R_SNAP}: {n} vertex(es) of feature {fid} snapped onto its outline "
                                      f"added to it (moved under 1 grid step, so the two share them)")
