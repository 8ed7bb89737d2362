"""The 3D boundary walk for unions of vertical prisms (building parts), exact on the snap grid.

Input: footprints (a polygon with holes, extruded from ``base`` to ``top``), the parts of one or
many building clusters. Output: the closed, outward-oriented boundary shells of their union, with
coplanar adjacent faces merged into planar polygons with holes, and the ground outlines.

How (paper section 3.1.2, specialised to the facets city parts have: every facet is vertical or
horizontal). All facets' traces on the ground are cut against each other once, in one exact 2D
arrangement (:mod:`.walk2d`): every wall of the result stands on a piece of it and every roof or
floor is a union of its faces, so one snap rounding serves every facet and the facets meet
exactly. Each face of the arrangement knows the parts over it, hence the set of heights it is
solid at (a union of z-intervals). Then:

* a wall stands on a piece wherever exactly one side is solid (the solid side's interval set
  minus the other's), facing the empty side;
* a roof lies at the upper end, a floor at the lower end, of each interval of a face; the roof
  (floor) polygons at one level are the boundaries of those faces, walked with the 2D rule;
* walls in one plane facing one way are merged by a second 2D walk in the plane's (p, z)
  coordinates (all planes at once, side by side);
* vertices where another facet's corner lies on an edge are inserted (T-junctions closed), and
  vertices where the surface runs straight on are removed;
* shells are collected by walking from facet to facet across edges; where more than two facets
  meet at an edge (parts touching along an edge), the walk continues on the facet with the
  smallest dihedral angle through the solid, which keeps the touching parts separate shells
  (non_manifold = "separate"); vertices shared that way are split per shell;
* shells with negative volume bound enclosed voids (never reached from outside): left out, the
  void counts as solid. Open courtyards are not enclosed and stay.

non_manifold = "bridge" closes each edge or vertex contact with a bridge prism one grid step wide
and runs the walk again. Every such place is reported in the notes.

Cost. Every step works on flat arrays for all parts at once (the loops of all faces laid end to
end, with lengths and owners; sorts and packed keys instead of per-face dicts), so a city costs a
few dozen array passes over its corners; Python loops run only over the rare cases (pinched loops,
holes, non-manifold edges, self-touching shells). The output is the same, byte for byte, as the
per-face formulation it replaced (bench/README.md has the timings).

Modules: this one holds the outline (:func:`unite_prisms`, the arrangement, roofs and floors, the
result); :mod:`.walk3d_loops` the flat-array steps on loops (intervals, polygons, walls,
conformity); :mod:`.walk3d_shells` the shells and their measures; :mod:`.walk_faces` the
conforming triangulation of the faces (:class:`WalkPolyhedron`).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from cityseam.core.model import Footprint, Polyhedron, paused_gc
from cityseam.core.tolerances import Tolerances

from .walk2d import Segments, WalkError, boundary_loops_flat, build_arrangement, expand, from_grid, loop_area2, to_grid
from .walk3d_loops import (
    assemble_flat,
    cycle_area2,
    drop_straight,
    gather,
    insert_vertical,
    member,
    merge_intervals_flat,
    merge_walls,
    split_pinched_flat,
    wall_intervals,
)
from .walk3d_shells import Shells, measures_flat, self_touching_shells, shells_measures, split_multi_edges, split_shells
from .walk_faces import WalkPolyhedron, triangulate_checked

__all__ = ["PrismUnion", "unite_prisms", "GridPrism", "WalkPolyhedron", "triangulate_checked"]


@dataclass
class GridPrism:
    """A prism: rings on the grid (list of (n,2) int64: shell CCW first, holes CW), base < top (metres).

    Heights need no grid: the walk only compares them (they become ranks among the distinct levels).
    """

    rings: list[np.ndarray]
    base: float
    top: float


@dataclass
class PrismUnion:
    """The union's boundary in metres.

    polyhedra: closed shells (one per manifold piece). shell_labels: per shell, the indices of the
    input prisms whose solid it bounds. volume (m^3, enclosed voids counted as solid), area (m^2).
    bottom_outlines: ground loops (n,3) at z = 0, outer CCW, holes CW (seen from above).
    notes: non-manifold places, voids, bridges.
    """

    polyhedra: list[Polyhedron]
    shell_labels: list[list[int]]
    volume: float
    area: float
    bottom_outlines: list[np.ndarray]
    notes: list[str] = field(default_factory=list)
    nonmanifold: list[tuple] = field(default_factory=list)  # grid places: ("edge", a, b) / ("vertex", p)
    shell_volumes: list[float] = field(default_factory=list)
    shell_areas: list[float] = field(default_factory=list)
    shell_outlines: list[list[np.ndarray]] = field(default_factory=list)
    shell_notes: list[list[str]] = field(default_factory=list)
    rounded: int = 0  # crossings of part outlines snap-rounded to the grid
    rounded_labels: np.ndarray = field(default=None)  # per such crossing: the index of one of its prisms


def grid_prisms(footprints: list[Footprint], tol: Tolerances) -> list[GridPrism]:
    """Footprints to grid prisms (rings snapped, repeated closing vertex dropped)."""
    rings_m = [np.asarray(r, float)[:, :2] for fp in footprints for r in [fp.shell, *fp.holes]]
    if not rings_m:
        return []
    lens = np.array([len(r) for r in rings_m], np.int64)
    g = to_grid(np.concatenate(rings_m), tol)
    starts = np.cumsum(lens) - lens
    ends = starts + lens
    closed = np.zeros(len(lens), bool)
    two = np.flatnonzero(lens > 1)
    closed[two] = np.all(g[starts[two]] == g[ends[two] - 1], axis=1)
    ends = ends - closed
    rs = [g[a:b] for a, b in zip(starts.tolist(), ends.tolist())]
    out = []
    k = 0
    for fp in footprints:
        n = 1 + len(fp.holes)
        out.append(GridPrism(rs[k:k + n], float(fp.base), float(fp.top)))
        k += n
    return out


MIN_BRIDGE_STEPS = 20
"""A bridge is at least this many grid steps wide: narrower, it forces triangles of that size."""


def bridge_steps(width: float, precision: float) -> int:
    """Half a bridge's width in grid steps: ``width`` (m, None for the least) rounded up to an even
    number of steps, at least MIN_BRIDGE_STEPS. The bridge is 2 x this x precision wide."""
    w = max(float(width or 0.0), MIN_BRIDGE_STEPS * precision)
    return max(1, int(np.ceil(w / (2.0 * precision) - 1e-9)))


def unite_prisms(prisms: list[GridPrism], tol: Tolerances, non_manifold: str = "separate",
                 check: bool = True, bridge_width: float = None, names: list = None) -> PrismUnion:
    """Boundary of the union of grid prisms (see the module docstring). Raises WalkError.

    bridge_width: the width (m) of the bridges of non_manifold = "bridge" (see :func:`bridge_steps`);
    names: per prism, a name for the notes (default its index)."""
    with paused_gc():
        return _unite_prisms(prisms, tol, non_manifold, check, bridge_width, names)


def _unite_prisms(prisms, tol, non_manifold, check, bridge_width=None, names=None):
    res = _unite(prisms, tol, check)
    if non_manifold == "bridge" and res.nonmanifold:
        hs = bridge_steps(bridge_width, tol.precision)
        width = 2 * hs * tol.precision
        bridges = _bridges(res.nonmanifold, tol.precision, hs)
        res2 = _unite(list(prisms) + bridges, tol, check)
        n_in = len(prisms)
        res2.shell_labels = [[k for k in lab if k < n_in] for lab in res2.shell_labels]
        bridged = []
        for place, note in zip(res.nonmanifold, [n for n in res.notes if "non-manifold" in n]):
            parts = _parts_at(prisms, place, tol)
            who = ", ".join(str(names[k]) if names is not None else str(k) for k in parts)
            bridged.append((np.asarray(place[1][:2], float) * tol.precision, float(place[1][2]),
                            "bridged " + note.replace("kept as separate shells",
                                                      f"closed by a bridge {width:.3f} m wide")
                            + (f" between parts {who}" if who else "")))
        res2.notes = [b[2] for b in bridged] + [n for n in res2.notes if "non-manifold" in n] + [
            n for n in res.notes if "non-manifold" not in n]
        _attribute(res2, bridged)
        return res2
    return res


def _parts_at(prisms, place, tol) -> list[int]:
    """The prisms touching a non-manifold place (grid xy, z m): those with a ring corner at its
    first point's xy (or, for a horizontal edge, an edge through it) and its z in [base, top]."""
    p = np.asarray(place[1][:2], np.int64)
    z = float(place[1][2])
    out = []
    for k, pr in enumerate(prisms):
        if not pr.base <= z <= pr.top:
            continue
        for r in pr.rings:
            r = np.asarray(r, np.int64)
            q = np.roll(r, -1, axis=0)
            cross = (q[:, 0] - r[:, 0]) * (p[1] - r[:, 1]) - (q[:, 1] - r[:, 1]) * (p[0] - r[:, 0])
            on = (cross == 0) & (np.minimum(r[:, 0], q[:, 0]) <= p[0]) & (p[0] <= np.maximum(r[:, 0], q[:, 0])) \
                & (np.minimum(r[:, 1], q[:, 1]) <= p[1]) & (p[1] <= np.maximum(r[:, 1], q[:, 1]))
            if on.any():
                out.append(k)
                break
    return out


def _attribute(res: PrismUnion, bridged) -> None:
    """Adds each bridge note (xy m, z m, note) to the notes of the first shell of res whose box
    holds the place (the bridge joined the shells there into it)."""
    boxes = [(p.vertices.min(axis=0), p.vertices.max(axis=0)) for p in res.polyhedra]
    for xy, z, note in bridged:
        q = np.array([xy[0], xy[1], z])
        for k, (lo, hi) in enumerate(boxes):
            if np.all(q >= lo - 1e-9) and np.all(q <= hi + 1e-9):
                res.shell_notes[k].append(note)
                break


def _bridges(places, step: float, hs: int = 1) -> list[GridPrism]:
    """Bridge prisms 2 x hs grid steps wide over each non-manifold edge / vertex (places: xy grid,
    z metres): a square column centred on a vertical edge, along its length; a bar along a
    horizontal edge (hs steps past its ends) and a cube centred on a vertex, both reaching hs
    steps (``step``, m, each) above and below it, never below z = 0."""
    out = []
    half = hs * step
    for place in places:
        if place[0] == "edge":
            a, b = np.asarray(place[1]), np.asarray(place[2])
            if a[0] == b[0] and a[1] == b[1]:  # vertical edge
                x, y = int(a[0]), int(a[1])
                sq = np.array([[x - hs, y - hs], [x + hs, y - hs], [x + hs, y + hs], [x - hs, y + hs]], np.int64)
                out.append(GridPrism([sq], float(min(a[2], b[2])), float(max(a[2], b[2]))))
            else:  # horizontal edge at z
                d = (b - a)[:2].astype(float)
                u = d / np.hypot(*d)
                n = np.array([-u[1], u[0]])
                o = np.round(n * hs).astype(np.int64)
                if not o.any():
                    o = np.sign(np.round(n * 2)).astype(np.int64)
                e = np.round(u * hs).astype(np.int64)
                p0, p1 = a[:2].astype(np.int64) - e, b[:2].astype(np.int64) + e
                ring = np.array([p0 - o, p1 - o, p1 + o, p0 + o], np.int64)
                if loop_area2(ring) < 0:
                    ring = ring[::-1].copy()
                z = float(a[2])
                out.append(GridPrism([ring], max(0.0, z - half), z + half))
        else:
            p = np.asarray(place[1])
            x, y, z = int(p[0]), int(p[1]), float(p[2])
            sq = np.array([[x - hs, y - hs], [x + hs, y - hs], [x + hs, y + hs], [x - hs, y + hs]], np.int64)
            out.append(GridPrism([sq], max(0.0, z - half), z + half))
    return out


def _unite(prisms: list[GridPrism], tol: Tolerances, check: bool) -> PrismUnion:
    notes: list[str] = []
    rings, labels = [], []
    for k, pr in enumerate(prisms):
        if pr.top <= pr.base:
            notes.append(f"prism {k}: no height on the {tol.precision} m grid, left out")
            continue
        for r in pr.rings:
            rings.append(r)
            labels.append(k)
    arr = build_arrangement(Segments.from_rings(rings, labels))
    if arr.n_pieces == 0:
        return PrismUnion([], [], 0.0, 0.0, [], notes)
    zf = np.array([[p.base, p.top] for p in prisms], np.float64).reshape(-1, 2)
    zl, zr = np.unique(zf, return_inverse=True)  # the distinct levels (m); heights as ranks from here on
    zr = zr.reshape(-1, 2)
    base, top = zr[:, 0].astype(np.int64), zr[:, 1].astype(np.int64)
    ground = int(np.searchsorted(zl, 0.0)) if np.any(zl == 0.0) else -1
    nc, ne = arr.n_cycles, arr.n_pieces
    nz = len(zl) + 1
    n_prisms = len(prisms)
    # z-interval set of every face (cycle) of the arrangement, from the prisms over it:
    # iv_c, iv_a, iv_b sorted by (cycle, a), disjoint, touching intervals merged
    iv_c, iv_a, iv_b = merge_intervals_flat(np.repeat(np.arange(nc), np.diff(arr.cl_start)),
                                            base[arr.cl_label], top[arr.cl_label], nz)
    iv_start = np.searchsorted(iv_c, np.arange(nc + 1))
    origin, target = arr.origin(), arr.target()
    vol2 = _volume2(arr.points, origin, target, arr.cycle, nc, zl, iv_c, iv_a, iv_b, iv_start)
    # ---- roofs (kind 0) and floors (kind 1): per level, the boundary of the faces ending there
    fv_r, glen, loop_face_r, normals_r, bottom, face_lab_f, face_lab_k = _roofs_and_floors(
        arr, origin, iv_c, iv_a, iv_b, iv_start, nz, base, top, ground, n_prisms)
    nf_r = len(normals_r)
    # ---- walls: per half-edge, the heights where the face on its left is solid and the right one not
    wall_h, wall_z0, wall_z1 = wall_intervals(arr.cycle, iv_start, iv_a, iv_b, ne)
    fv_w, len_w, lf_w, normals_w = merge_walls(arr, wall_h, wall_z0, wall_z1)
    fv = np.concatenate([fv_r, fv_w]) if len(fv_w) else fv_r
    lens = np.concatenate([glen, len_w])
    loop_face = np.concatenate([loop_face_r, lf_w + nf_r])
    normals = np.concatenate([normals_r, normals_w]) if len(normals_w) else normals_r
    nf = nf_r + len(normals_w)
    bottom = np.concatenate([bottom, np.zeros(len(normals_w), bool)])
    # ---- conformity: corners lying on vertical edges inserted; straight-on vertices dropped
    fv, lens, vv = insert_vertical(fv, lens)
    fv, lens, vv = drop_straight(fv, lens, vv)
    # ---- shells: walk facet to facet, smallest dihedral angle through the solid at shared edges
    sh = split_shells(fv, lens, loop_face, nf, normals, vv)
    places = _between_shells(sh)
    Vm, override, vols, areas = _shell_measures_m(sh, tol, zl, check)
    bottom_by_shell = _ground_outlines(sh, Vm, bottom, override)
    kept = _kept_shells(sh, Vm, vols, areas, override, bottom_by_shell, face_lab_f, face_lab_k, n_prisms)
    polyhedra, shell_labels, shell_vol, shell_area, shell_out, shell_notes, voids, volume_voids, keep_sh = kept
    _place_notes(notes, shell_notes, voids, places, polyhedra, keep_sh, override, Vm, sh, tol, zl)
    volume = vol2 / 2.0 * tol.precision ** 2 - volume_voids
    places = [(p[0], *[[int(q[0]), int(q[1]), float(zl[q[2]])] for q in p[1:]]) for p in places]
    bottom_outlines = [lp for so in shell_out for lp in so]
    return PrismUnion(polyhedra, shell_labels, float(volume), float(sum(shell_area)), bottom_outlines, notes,
                      places, shell_vol, shell_area, shell_out, shell_notes, arr.rounded, arr.rounded_labels)


def _between_shells(sh: Shells) -> list:
    """The shells' non-manifold places but the vertices whose copies all belong to one shell (a
    face's hole touching its outer loop at a point, e.g. a tower on a roof touching the roof's
    outline at a corner: the union goes on there, nothing to note or bridge)."""
    out = []
    for pl in sh.places:
        if pl[0] == "vertex":
            at = np.flatnonzero(np.all(sh.V == np.asarray(pl[1], np.int64), axis=1))
            if len(np.unique(np.searchsorted(sh.v_start, at, side="right"))) < 2:
                continue
        out.append(pl)
    return out


def _volume2(pts, origin, target, cyc, nc, zl, iv_c, iv_a, iv_b, iv_start):
    """Twice the exact volume in grid units^2 x metres: the sum over the arrangement's cycles of
    (twice the signed area) x (solid height), in cycle order (int, float or 0)."""
    area2 = cycle_area2(pts, origin, target, cyc, nc)
    hgt = zl[iv_b] - zl[iv_a]
    hsum = np.zeros(nc)
    rank_in = np.arange(len(iv_c)) - iv_start[iv_c]
    for j in range(int(rank_in.max()) + 1 if len(rank_in) else 0):
        m = rank_in == j
        hsum[iv_c[m]] += hgt[m]
    has = np.flatnonzero(np.diff(iv_start) > 0)
    if len(has) == 0:
        vol2 = 0
    elif area2.dtype == object:
        vol2 = sum(int(a) * float(h) for a, h in zip(area2[has], hsum[has]))
    else:
        vol2 = float(np.cumsum(area2[has].astype(np.float64) * hsum[has])[-1])
    return vol2


def _roofs_and_floors(arr, origin, iv_c, iv_a, iv_b, iv_start, nz, base, top, ground, n_prisms):
    """The roof (kind 0) and floor (kind 1) faces: per level, the boundary of the arrangement's faces
    whose solid ends there, walked with the 2D rule, split where pinched and assembled into polygons.

    Returns (corners (n,3) int64 (grid x, y, level rank), loop lengths, loop -> face, normals (f,3)
    int64, bottom (f,) bool: floors at z = 0, face_lab_f, face_lab_k: the (face, prism) label pairs)."""
    pts = arr.points
    cyc = arr.cycle
    ne = arr.n_pieces
    h_all = np.arange(2 * ne)
    twin_c = cyc[h_all ^ 1]
    ow, pos = expand(iv_start[cyc], iv_start[cyc + 1])
    zt, zb = iv_b[pos], iv_a[pos]
    keep_t = ~member(twin_c[ow] * nz + zt, iv_c * nz + iv_b)
    keep_b = ~member(twin_c[ow] * nz + zb, iv_c * nz + iv_a)
    H = np.concatenate([ow[keep_t], ow[keep_b]])
    K = np.concatenate([np.zeros(int(keep_t.sum()), np.int64), np.ones(int(keep_b.sum()), np.int64)])
    Z = np.concatenate([zt[keep_t], zb[keep_b]])
    o = np.lexsort((Z, K, H))
    H, K, Z = H[o], K[o], Z[o]
    zk = Z * 2 + K
    uzk, first, inv = np.unique(zk, return_index=True, return_inverse=True)
    by_first = np.argsort(first, kind="stable")
    g_of = np.empty(len(uzk), np.int64)
    g_of[by_first] = np.arange(len(uzk))
    G = g_of[inv.reshape(-1)]
    level_zk = uzk[by_first]  # per group g: z * 2 + kind
    lsel, lstart, lhs = boundary_loops_flat(arr, H, G)
    nL = len(lsel)
    lzk = level_zk[lsel]
    lz, lkind = lzk // 2, lzk % 2
    lown = np.repeat(np.arange(nL), np.diff(lstart))
    # labels of each loop: the prisms over its faces that end at the level
    cw, cpos = expand(arr.cl_start[cyc[lhs]], arr.cl_start[cyc[lhs] + 1])
    ll, lk = lown[cw], arr.cl_label[cpos]
    okl = np.where(lkind[ll] == 0, top[lk] == lz[ll], base[lk] == lz[ll])
    loop_labs = np.unique(ll[okl] * n_prisms + lk[okl])
    # simple loops (a loop through a vertex twice is split), then polygons per level
    P, plen, psrc = split_pinched_flat(pts[origin[lhs]], np.diff(lstart), origin[lhs], len(pts))
    outer, f_loops, f_n = assemble_flat(P, plen, lzk[psrc])
    f_zk = lzk[psrc[outer]]
    f_kind = f_zk % 2
    nf_r = len(outer)
    loop_face_r = np.repeat(np.arange(nf_r), f_n)
    rev = (lzk[psrc[f_loops]] % 2) == 1
    gi_, glen = gather(plen, f_loops, rev)
    fv_r = np.column_stack([P[gi_], np.repeat(lzk[psrc[f_loops]] // 2, glen)])
    normals_r = np.zeros((nf_r, 3), np.int64)
    normals_r[:, 2] = np.where(f_kind == 0, 1, -1)
    bottom = np.zeros(nf_r, bool)
    bottom[(f_kind == 1) & (f_zk // 2 == ground)] = True
    # face labels: (face, prism) pairs from the outer loop's source loop
    src_o = psrc[outer]
    s0 = np.searchsorted(loop_labs, src_o * n_prisms)
    s1 = np.searchsorted(loop_labs, (src_o + 1) * n_prisms)
    fo, fpos = expand(s0, s1)
    face_lab_f, face_lab_k = fo, loop_labs[fpos] % n_prisms
    return fv_r, glen, loop_face_r, normals_r, bottom, face_lab_f, face_lab_k


def _shell_measures_m(sh: Shells, tol: Tolerances, zl: np.ndarray, check: bool):
    """The shells' vertices in metres and their measures. Returns (Vm (nv,3) m, override {shell:
    (vertices, faces)} for shells touching themselves along an edge (a vertex per face pair),
    signed volumes (n_shells,) m^3, areas (n_shells,) m^2). Raises WalkError if check and a shell
    is not closed."""
    Vm = np.empty(sh.V.shape, np.float64)
    Vm[:, :2] = from_grid(sh.V[:, :2], tol)
    Vm[:, 2] = zl[sh.V[:, 2]]
    # shells touching themselves along an edge get a vertex per face pair (rare: done per shell)
    flagged = self_touching_shells(sh)
    override = {}
    for s in flagged.tolist():
        vm, sf = split_multi_edges(Vm[sh.v_start[s]:sh.v_start[s + 1]], sh.shell_faces(s))
        override[s] = (vm, sf)
    closed_all, vols, areas = measures_flat(Vm, sh, flagged)
    if override:
        ks = sorted(override)
        c2, v2, a2 = shells_measures([override[s] for s in ks])
        closed_all = closed_all and c2
        vols[ks], areas[ks] = v2, a2
    if check and not closed_all:
        raise WalkError("a shell is not closed after the walk (internal error)")
    return Vm, override, vols, areas


def _ground_outlines(sh: Shells, Vm: np.ndarray, bottom: np.ndarray, override: dict) -> list[list[np.ndarray]]:
    """Per shell, the ground outlines (n,3) m: its bottom faces' loops reversed (seen from above),
    in face order."""
    n_sh = sh.n_shells
    bl = np.flatnonzero(bottom[sh.loop_face])  # loops (shell-major order) of bottom faces
    bidx, blen = gather(sh.loop_len, bl, np.ones(len(bl), bool))
    bottom_by_shell: list[list[np.ndarray]] = [[] for _ in range(n_sh)]
    if len(bl):
        gc = sh.loc_global[bidx]
        bv = Vm[gc]
        be = np.cumsum(blen).tolist()
        bsplit = [bv[x - n:x] for x, n in zip(be, blen.tolist())]
        for s, lp in zip(sh.loop_shell[bl].tolist(), bsplit):
            bottom_by_shell[s].append(lp)
    for s, (vm, sf) in override.items():  # their loops may have gained vertices
        fids = sh.face_order[sh.face_start[s]:sh.face_start[s + 1]]
        bottom_by_shell[s] = [vm[lp[::-1]] for f, floops in zip(fids.tolist(), sf) if bottom[f] for lp in floops]
    return bottom_by_shell


def _kept_shells(sh: Shells, Vm, vols, areas, override, bottom_by_shell, face_lab_f, face_lab_k, n_prisms):
    """The shells of positive volume as WalkPolyhedra with their labels (the prisms of their roof
    and floor faces), measures, outlines and (empty) notes; those of negative volume bound enclosed
    voids and are left out. Returns (polyhedra, shell_labels, shell_vol, shell_area, shell_out,
    shell_notes, voids [(grid lo, grid hi, m^3)], volume_voids (m^3, <= 0), keep_sh (shell ids))."""
    n_sh = sh.n_shells
    # shell labels: prisms of the roof and floor faces of each shell
    sl = np.unique(sh.shell_of[face_lab_f] * n_prisms + face_lab_k)
    sl_start = np.searchsorted(sl // n_prisms, np.arange(n_sh + 1))
    sl_k = (sl % n_prisms).tolist()
    loc = sh.loc
    lst = sh.loop_start.tolist()
    loop_arrs = [loc[x:y] for x, y in zip(lst[:-1], lst[1:])]
    fls = sh.face_loop_start
    faces_all = [[loop_arrs[i]] for i in fls[:-1].tolist()]
    for f in np.flatnonzero(np.diff(fls) > 1).tolist():  # faces with holes
        faces_all[f] = loop_arrs[fls[f]:fls[f + 1]]
    polyhedra, shell_labels, shell_vol, shell_area, shell_out, shell_notes = [], [], [], [], [], []
    voids = []
    volume_voids = 0.0
    keep_sh = []
    fs = sh.face_start.tolist()
    vs = sh.v_start.tolist()
    for s, (vol, area) in enumerate(zip(vols.tolist(), areas.tolist())):
        if vol < 0:
            vg = sh.V[vs[s]:vs[s + 1]]
            voids.append((vg.min(axis=0), vg.max(axis=0), -vol))
            volume_voids += vol
            continue
        if s in override:
            verts_m, sfaces = override[s]
        else:
            verts_m, sfaces = Vm[vs[s]:vs[s + 1]], faces_all[fs[s]:fs[s + 1]]
        polyhedra.append(WalkPolyhedron(vertices=verts_m, faces=sfaces))
        shell_labels.append(sl_k[sl_start[s]:sl_start[s + 1]])
        shell_vol.append(vol)
        shell_area.append(area)
        shell_out.append(bottom_by_shell[s])
        shell_notes.append([])
        keep_sh.append(s)
    return polyhedra, shell_labels, shell_vol, shell_area, shell_out, shell_notes, voids, volume_voids, keep_sh


def _place_notes(notes, shell_notes, voids, places, polyhedra, keep_sh, override, Vm, sh: Shells, tol, zl):
    """Notes on the enclosed voids and the non-manifold places (grid), in metres: appended to
    notes and to the notes of the first kept shell whose box holds the place."""
    def metres(vg):
        vg = np.asarray(vg)
        m = np.empty(vg.shape, np.float64)
        m[..., :2] = from_grid(vg[..., :2], tol)
        m[..., 2] = zl[vg[..., 2].astype(np.int64)]
        return m

    if polyhedra:
        ks = np.asarray(keep_sh, np.int64)
        blo = np.minimum.reduceat(Vm, sh.v_start[:-1], axis=0)[ks]
        bhi = np.maximum.reduceat(Vm, sh.v_start[:-1], axis=0)[ks]
        for i, s in enumerate(keep_sh):
            if s in override:
                blo[i], bhi[i] = polyhedra[i].vertices.min(axis=0), polyhedra[i].vertices.max(axis=0)
    else:
        blo = bhi = np.zeros((0, 3))

    def owners(pts_m):
        """Per point (q,3) m: the first kept shell whose box holds it (or None)."""
        out = []
        for c0 in range(0, len(pts_m), 256):
            q = pts_m[c0:c0 + 256]
            inb = (np.all(q[:, None, :] >= blo[None] - 1e-9, axis=2)
                   & np.all(q[:, None, :] <= bhi[None] + 1e-9, axis=2))
            first = np.argmax(inb, axis=1) if inb.shape[1] else np.zeros(len(q), np.int64)
            has = inb.any(axis=1) if inb.shape[1] else np.zeros(len(q), bool)
            out += [int(f) if h else None for f, h in zip(first.tolist(), has.tolist())]
        return out

    msgs, where = [], []
    for lo, hi, v in voids:
        c = (metres(lo) + metres(hi)) / 2.0
        msgs.append(f"enclosed void of {v:.3f} m^3 near ({c[0]:.3f}, {c[1]:.3f}, {c[2]:.3f}) m left out "
                    "(counted as solid)")
        where.append(c)
    for place in places:
        xyz = metres(place[1])
        if place[0] == "edge":
            xyz2 = metres(place[2])
            msg = ("non-manifold edge (parts touch along an edge) from ({:.3f}, {:.3f}, {:.3f}) to "
                   "({:.3f}, {:.3f}, {:.3f}) m: kept as separate shells".format(*xyz, *xyz2))
        else:
            msg = ("non-manifold vertex (parts touch at a point) at ({:.3f}, {:.3f}, {:.3f}) m: "
                   "kept as separate shells".format(*xyz))
        msgs.append(msg)
        where.append(xyz)
    if msgs:
        for msg, k in zip(msgs, owners(np.array(where, np.float64).reshape(-1, 3))):
            notes.append(msg)
            if k is not None:
                shell_notes[k].append(msg)
