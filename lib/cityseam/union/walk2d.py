"""The 2D boundary walk (Camelli, Lien et al. 2012, section 3.1.1) on the snap grid, exact.

All geometry here is in *grid units*: int64 coordinates, a coordinate being
``round(x / tol.precision)`` in the local frame. Every predicate (orientation, point on segment,
angular order) is evaluated exactly in integers; the only inexact step is the position of a
proper crossing of two segments, which is snap-rounded to the nearest grid point
(``floor(v + 1/2)`` of the exact rational, so the same crossing gives the same point whichever
pair of segments produced it). Segments moved by rounding are checked again (a bounded number of
rounds; more raises :class:`cityseam.union.UnionFailed`).

The walk. The input rings are cut at each other's intersections into *pieces* (an arrangement;
candidate pairs come from a uniform grid index, so only segments whose boxes share a cell are
tested). Each piece carries, per input label (polygon), its winding contribution: the number of
times the label's rings run along it one way minus the other. At every vertex the walk leaves on
the outgoing piece making the smallest clockwise angle with the piece it came in on (the largest
right turn, measured from the reversed incoming direction), which traces each face of the
arrangement with the face on its left; started from the rightmost vertex on the piece whose
outward side faces +x it is exactly the paper's outer-boundary walk. Winding numbers are carried
across pieces from the unbounded face, so each face knows which labels cover it (non-zero rule:
bow-ties count both lobes). The boundary of any selection of faces (the union: covered by any
label; a roof level: covered below and not above) is then walked again with the same
smallest-clockwise-turn rule restricted to boundary pieces, which splits loops that only touch at
a vertex into separate simple loops. Outer loops come out counter-clockwise, holes clockwise.

Degenerate input handled exactly: shared and collinear overlapping edges (their contributions add
up on one piece and cancel where two polygons meet), duplicates, a vertex on another polygon's
edge (T-junctions), touching at a vertex, self-intersecting rings, zero-area rings, open
polychains (reported and left out: they bound no area).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Optional

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import breadth_first_order

from cityseam.core.tolerances import Tolerances

GRID_LIMIT = 2 ** 40  # |grid coordinate| bound: keeps every orientation product inside int64
MAX_ROUNDS = 8  # snap-rounding rounds before a cluster is given up


class WalkError(Exception):
    """The walk could not finish (grid overflow, snap rounding did not settle, open shell)."""


# ------------------------------------------------------------------------------------------------
# grid and exact predicates
# ------------------------------------------------------------------------------------------------

def to_grid(points: np.ndarray, tol: Tolerances) -> np.ndarray:
    """Snap (n,d) metre coordinates to int64 grid units (multiples of tol.precision)."""
    g = np.round(np.asarray(points, dtype=float) / tol.precision)
    if g.size and np.abs(g).max() >= GRID_LIMIT:
        raise WalkError(f"coordinates too far from the local origin for the {tol.precision} m grid")
    return g.astype(np.int64)


def from_grid(points: np.ndarray, tol: Tolerances) -> np.ndarray:
    """Grid units back to metres (float64)."""
    return np.asarray(points, dtype=np.float64) * tol.precision


def unique_rows(a: np.ndarray):
    """np.unique(a, axis=0, return_inverse=True) for int64 rows, fast: rows packed into one int64
    key when their ranges fit (lexicographic order kept), else numpy's row unique."""
    a = np.asarray(a, np.int64)
    if len(a) == 0:
        return a.reshape(0, a.shape[1] if a.ndim == 2 else 0), np.zeros(0, np.int64)
    lo = a.min(axis=0)
    span = a.max(axis=0) - lo + 1
    if float(np.prod(span.astype(float))) < 2.0 ** 62:
        key = np.zeros(len(a), np.int64)
        for j in range(a.shape[1]):
            key = key * int(span[j]) + (a[:, j] - lo[j])
        uk, inv = np.unique(key, return_inverse=True)
        out = np.empty((len(uk), a.shape[1]), np.int64)
        rest = uk.copy()
        for j in range(a.shape[1] - 1, -1, -1):
            out[:, j] = rest % int(span[j]) + lo[j]
            rest //= int(span[j])
        return out, inv.reshape(-1)
    # lexicographic sort of the rows (what np.unique(axis=0) gives, without its structured-dtype sort)
    order = np.lexsort(a.T[::-1])
    srt = a[order]
    new = np.ones(len(a), bool)
    new[1:] = np.any(srt[1:] != srt[:-1], axis=1)
    inv = np.empty(len(a), np.int64)
    inv[order] = np.cumsum(new) - 1
    return srt[new], inv


def _cross(ax, ay, bx, by):
    return ax * by - ay * bx


def _orient(px, py, qx, qy, rx, ry):
    """Sign-exact orientation (q - p) x (r - p) in int64 (inputs int64 arrays)."""
    return (qx - px) * (ry - py) - (qy - py) * (rx - px)


def perm_cycles(nxt: np.ndarray):
    """The cycles of a permutation nxt (n,): (number of cycles, (n,) cycle label).

    Labels number the cycles by their smallest element (what scipy's connected_components gives
    for the graph i -> nxt[i], strong or undirected), found by pointer jumping: after step i every
    element knows the smallest index among its next 2^i; a step that changes nothing ends it.
    """
    n = len(nxt)
    m = np.arange(n)
    p = np.asarray(nxt, np.int64)
    while True:
        m2 = np.minimum(m, m[p])
        if np.array_equal(m2, m):
            break
        m = m2
        p = p[p]
    is_min = np.zeros(n, bool)
    is_min[m] = True
    rank = np.cumsum(is_min) - 1
    return int(is_min.sum()), rank[m]


def components(n: int, u: np.ndarray, v: np.ndarray):
    """Connected components of the undirected graph on n nodes with edges u-v: (count, (n,) label).

    Labels number the components by their smallest node, as scipy's connected_components does (the
    same labels, so outputs do not change), found by hooking and pointer jumping: every root takes
    the smallest root across its edges, then every node jumps to its root; a round that changes
    nothing ends it (O(log n) rounds). A tenth of scipy's time on the walk's small graphs, which is
    mostly its checks and sparse-matrix conversions.
    """
    lab = np.arange(n)
    u = np.asarray(u, np.int64)
    v = np.asarray(v, np.int64)
    if len(u):
        while True:
            lu, lv = lab[u], lab[v]
            diff = lu != lv
            if not diff.any():
                break
            lu, lv = lu[diff], lv[diff]
            np.minimum.at(lab, np.maximum(lu, lv), np.minimum(lu, lv))
            while True:
                nl = lab[lab]
                if np.array_equal(nl, lab):
                    break
                lab = nl
    is_root = lab == np.arange(n)
    rank = np.cumsum(is_root) - 1
    return int(is_root.sum()), rank[lab]


def _round_div(num: int, den: int) -> int:
    """floor(num / den + 1/2) for Python ints, den > 0."""
    return (2 * num + den) // (2 * den)


def _half(dx: np.ndarray, dy: np.ndarray) -> np.ndarray:
    """Angular half-plane rank consistent with atan2 order on (-pi, pi]."""
    return np.where(dy < 0, 0, np.where(dy > 0, 2, np.where(dx > 0, 1, 3)))


# ------------------------------------------------------------------------------------------------
# candidate pairs from a uniform grid
# ------------------------------------------------------------------------------------------------

def _cells(lo: np.ndarray, hi: np.ndarray, cell: int):
    """Cells covered by boxes lo..hi (n,2): (owner index, cell key) arrays."""
    i0 = lo // cell
    i1 = hi // cell
    wx = i1[:, 0] - i0[:, 0] + 1
    wy = i1[:, 1] - i0[:, 1] + 1
    counts = wx * wy
    owner = np.repeat(np.arange(len(lo)), counts)
    start = np.repeat(np.cumsum(counts) - counts, counts)
    local = np.arange(int(counts.sum())) - start
    w = wx[owner]
    ix = i0[owner, 0] + local % w
    iy = i0[owner, 1] + local // w
    return owner, ix * (1 << 31) + iy


def _group_pairs(key: np.ndarray, owner: np.ndarray):
    """All pairs (i, j) of owners sharing a key, with that key (a pair sharing several keys repeats)."""
    order = np.argsort(key, kind="stable")
    k = key[order]
    o = owner[order]
    n = len(k)
    z = np.zeros(0, np.int64)
    if n < 2:
        return z, z, z
    brk = np.flatnonzero(np.diff(k)) + 1
    starts = np.concatenate([[0], brk])
    ends = np.concatenate([brk, [n]])
    size = ends - starts
    grp_end = np.repeat(ends, size)
    pos = np.arange(n)
    c = grp_end - pos - 1
    total = int(c.sum())
    if total == 0:
        return z, z, z
    first = np.repeat(pos, c)
    second = first + 1 + (np.arange(total) - np.repeat(np.cumsum(c) - c, c))
    return o[first], o[second], k[first]


def box_pairs(lo: np.ndarray, hi: np.ndarray, mark: Optional[np.ndarray] = None):
    """Pairs (i, j), i < j, of closed int64 boxes lo..hi (n,2) that overlap or touch, sorted.

    mark: (n,) bool; when given, only pairs with at least one marked box.
    """
    n = len(lo)
    z = np.zeros(0, np.int64)
    if n < 2 or (mark is not None and not mark.any()):
        return z, z
    ext = np.maximum(hi - lo, 0).max(axis=1)
    span = (hi.max(axis=0) - lo.min(axis=0)).max()
    q75 = int(np.partition(ext, (3 * (n - 1)) // 4)[(3 * (n - 1)) // 4])  # about the 75th percentile
    cell = int(max(1, q75, span / max(1.0, np.sqrt(n)) / 4))
    for _ in range(40):
        i0 = lo // cell
        i1 = hi // cell
        counts = (i1[:, 0] - i0[:, 0] + 1) * (i1[:, 1] - i0[:, 1] + 1)
        if counts.sum() <= 6 * n + 64:
            break
        cell *= 2
    owner, key = _cells(lo, hi, cell)
    if mark is not None:
        mk = np.unique(key[mark[owner]])
        i_ = np.searchsorted(mk, key)
        sel = mk[np.minimum(i_, len(mk) - 1)] == key
        owner, key = owner[sel], key[sel]
    i, j, kc = _group_pairs(key, owner)
    lox, loy, hix, hiy = lo[:, 0], lo[:, 1], hi[:, 0], hi[:, 1]
    ok = (lox[i] <= hix[j]) & (lox[j] <= hix[i])
    i, j, kc = i[ok], j[ok], kc[ok]
    ok = (loy[i] <= hiy[j]) & (loy[j] <= hiy[i])
    i, j, kc = i[ok], j[ok], kc[ok]
    # each pair once: in the cell that holds the lower-left corner of the two boxes' intersection
    ok = kc == (np.maximum(lox[i], lox[j]) // cell) * (1 << 31) + np.maximum(loy[i], loy[j]) // cell
    if mark is not None:
        ok &= mark[i] | mark[j]
    a, b = i[ok], j[ok]
    pk = np.sort(np.minimum(a, b) * (1 << 32) + np.maximum(a, b))
    return pk >> 32, pk & ((1 << 32) - 1)


# ------------------------------------------------------------------------------------------------
# arrangement of weighted directed segments
# ------------------------------------------------------------------------------------------------

@dataclass
class Segments:
    """Weighted directed segments: a row per (segment, label) contribution.

    a, b: (m,2) int64 endpoints; label: (m,) int64; weight: (m,) int64 (+1 along a ring).
    """

    a: np.ndarray
    b: np.ndarray
    label: np.ndarray
    weight: np.ndarray

    @classmethod
    def from_rings(cls, rings: list[np.ndarray], labels: list[int]) -> Segments:
        """Rings: open (n,2) int64 loops (last vertex joins the first); one label per ring."""
        keep = [k for k, r in enumerate(rings) if len(r) >= 2]
        if not keep:
            z = np.zeros((0, 2), np.int64)
            return cls(z, z.copy(), np.zeros(0, np.int64), np.zeros(0, np.int64))
        rs = [np.asarray(rings[k], dtype=np.int64).reshape(-1, 2) for k in keep]
        lens = np.array([len(r) for r in rs], np.int64)
        a = np.concatenate(rs)
        ends = np.cumsum(lens)
        nxt = np.arange(1, len(a) + 1)
        nxt[ends - 1] = ends - lens
        b = a[nxt]
        lab = np.repeat(np.asarray([labels[k] for k in keep], np.int64), lens)
        return cls(a, b, lab, np.ones(len(a), np.int64))


def _split_round(seg: Segments, dirty: Optional[np.ndarray] = None):
    """One round: cut every segment at every point of contact with another.

    dirty: (n,) bool, the segments with an end moved by snap rounding in the round before; only
    pairs with a dirty segment are tested (two clean ones were cut at every contact already:
    each is a piece of an earlier segment between its contact points). None: every pair.
    Returns (rows, the label of one segment of each crossing that was snap-rounded (k,) int64,
    dirty mask of the rows)."""
    a, b = seg.a, seg.b
    lo, hi = np.minimum(a, b), np.maximum(a, b)
    i, j = box_pairs(lo, hi, dirty)
    rx_all, ry_all = [], []
    ev_seg, ev_x, ev_y = [], [], []
    inexact = []  # per snap-rounded crossing: the index of its first segment
    if len(i):
        p1, p2, q1, q2 = a[i], b[i], a[j], b[j]
        d1 = np.sign(_orient(q1[:, 0], q1[:, 1], q2[:, 0], q2[:, 1], p1[:, 0], p1[:, 1]))
        d2 = np.sign(_orient(q1[:, 0], q1[:, 1], q2[:, 0], q2[:, 1], p2[:, 0], p2[:, 1]))
        d3 = np.sign(_orient(p1[:, 0], p1[:, 1], p2[:, 0], p2[:, 1], q1[:, 0], q1[:, 1]))
        d4 = np.sign(_orient(p1[:, 0], p1[:, 1], p2[:, 0], p2[:, 1], q2[:, 0], q2[:, 1]))

        def on_interior(pt, s0, s1, d):
            # pt collinear with s0 s1 (d == 0) and strictly between them
            v = s1 - s0
            t0 = np.einsum("ij,ij->i", pt - s0, v)
            t1 = np.einsum("ij,ij->i", pt - s1, -v)
            return (d == 0) & (t0 > 0) & (t1 > 0)

        for pt, _owner_pts, s0, s1, d, target in (
            (q1, j, p1, p2, d3, i), (q2, j, p1, p2, d4, i),
            (p1, i, q1, q2, d1, j), (p2, i, q1, q2, d2, j),
        ):
            m = on_interior(pt, s0, s1, d)
            if m.any():
                ev_seg.append(target[m])
                ev_x.append(pt[m, 0])
                ev_y.append(pt[m, 1])
        proper = (d1 * d2 < 0) & (d3 * d4 < 0)
        if proper.any():
            _crossings(i, j, p1, p2, q1, q2, proper, ev_seg, ev_x, ev_y, inexact, rx_all, ry_all)
    rows, ax, ay, bx, by = _pieces(seg, ev_seg, ev_x, ev_y)
    new_dirty = _rounded_ends(rx_all, ry_all, ax, ay, bx, by)
    return rows, seg.label[np.asarray(inexact, np.int64)], new_dirty


def _crossings(i, j, p1, p2, q1, q2, proper, ev_seg, ev_x, ev_y, inexact, rx_all, ry_all) -> None:
    """The proper crossings of segment pairs (i, j) (ends p1 p2 and q1 q2, (k,2) int64): the exact
    rational crossing point, snap-rounded to the grid (int64 where every product provably fits,
    Python integers for the rest). Appends the crossing as an event of both segments to ev_seg,
    ev_x, ev_y, and, where rounding moved it, the first segment to inexact and the point to
    rx_all, ry_all."""
    pi = np.flatnonzero(proper)
    A, B, C, E = p1[pi], p2[pi], q1[pi], q2[pi]
    dE, dA, dB, dAB = E - C, A - C, B - C, B - A
    small = np.maximum.reduce([np.abs(dE).max(axis=1), np.abs(dA).max(axis=1), np.abs(dB).max(axis=1),
                               np.abs(dAB).max(axis=1)]) < (1 << 29)
    o1 = dE[:, 0] * dA[:, 1] - dE[:, 1] * dA[:, 0]
    o2 = dE[:, 0] * dB[:, 1] - dE[:, 1] * dB[:, 0]
    o1 = np.where(small, o1, 0)
    o2 = np.where(small, o2, 1)
    den = o1 - o2
    fast = small & (np.abs(o1).astype(float) * np.abs(dAB).max(axis=1) < 2.0 ** 59) & (
        np.abs(den) < (1 << 59))
    sg = np.where(den < 0, -1, 1)
    den = np.where(fast, den * sg, 1)
    Nx = np.where(fast, dAB[:, 0] * o1 * sg, 0)
    Ny = np.where(fast, dAB[:, 1] * o1 * sg, 0)
    qx = np.floor_divide(2 * Nx + den, 2 * den)
    qy = np.floor_divide(2 * Ny + den, 2 * den)
    px_ = A[:, 0] + qx
    py_ = A[:, 1] + qy
    rnd = fast & ((qx * den != Nx) | (qy * den != Ny))
    inexact.extend(i[pi][rnd].tolist())
    rx_all.extend(px_[rnd].tolist())
    ry_all.extend(py_[rnd].tolist())
    for k in np.flatnonzero(~fast).tolist():
        ax_, ay_ = int(A[k, 0]), int(A[k, 1])
        bx_, by_ = int(B[k, 0]), int(B[k, 1])
        cx_, cy_ = int(C[k, 0]), int(C[k, 1])
        ex_, ey_ = int(E[k, 0]), int(E[k, 1])
        o1_ = (ex_ - cx_) * (ay_ - cy_) - (ey_ - cy_) * (ax_ - cx_)
        o2_ = (ex_ - cx_) * (by_ - cy_) - (ey_ - cy_) * (bx_ - cx_)
        den_ = o1_ - o2_
        numx = ax_ * den_ + (bx_ - ax_) * o1_
        numy = ay_ * den_ + (by_ - ay_) * o1_
        if den_ < 0:
            den_, numx, numy = -den_, -numx, -numy
        rx, ry = _round_div(numx, den_), _round_div(numy, den_)
        if rx * den_ != numx or ry * den_ != numy:
            inexact.append(int(i[pi][k]))
            rx_all.append(rx)
            ry_all.append(ry)
        px_[k] = rx
        py_[k] = ry
    px_ = np.asarray(px_, np.int64)
    py_ = np.asarray(py_, np.int64)
    for target in (i[pi], j[pi]):
        ev_seg.append(target)
        ev_x.append(px_)
        ev_y.append(py_)


def _pieces(seg: Segments, ev_seg, ev_x, ev_y):
    """Cut the segments at their events (lists of (k,) segment ids, x, y): endpoints and events
    sorted along each segment, consecutive distinct points joined. Returns (the pieces as Segments,
    their ends' coordinates ax, ay, bx, by (m,) int64)."""
    a, b = seg.a, seg.b
    n = len(a)
    sid = np.concatenate([np.arange(n), np.arange(n)] + ev_seg).astype(np.int64)
    xs = np.concatenate([a[:, 0], b[:, 0]] + ev_x).astype(np.int64)
    ys = np.concatenate([a[:, 1], b[:, 1]] + ev_y).astype(np.int64)
    kind = np.concatenate([np.zeros(n, np.int64), np.full(n, 2, np.int64),
                           np.ones(len(sid) - 2 * n, np.int64)])
    v = b[sid] - a[sid]
    t = (xs - a[sid, 0]) * v[:, 0] + (ys - a[sid, 1]) * v[:, 1]
    t = np.where(kind == 0, np.iinfo(np.int64).min, np.where(kind == 2, np.iinfo(np.int64).max, t))
    order = np.lexsort((ys, xs, t, sid))
    sid, xs, ys = sid[order], xs[order], ys[order]
    same = sid[1:] == sid[:-1]
    ax, ay, bx, by = xs[:-1][same], ys[:-1][same], xs[1:][same], ys[1:][same]
    owner = sid[:-1][same]
    keep = (ax != bx) | (ay != by)
    ax, ay, bx, by, owner = ax[keep], ay[keep], bx[keep], by[keep], owner[keep]
    rows = Segments(np.stack([ax, ay], 1), np.stack([bx, by], 1), seg.label[owner], seg.weight[owner])
    return rows, ax, ay, bx, by


def _rounded_ends(rx_all, ry_all, ax, ay, bx, by) -> np.ndarray:
    """(m,) bool: the pieces with an end at a snap-rounded point (rx_all, ry_all): they left their
    segment's line, so the next round tests them again."""
    if rx_all:
        rx_a, ry_a = np.asarray(rx_all, np.int64), np.asarray(ry_all, np.int64)
        x0 = min(int(ax.min()), int(bx.min()), int(rx_a.min()))
        y0 = min(int(ay.min()), int(by.min()), int(ry_a.min()))
        ky = max(int(ay.max()), int(by.max()), int(ry_a.max())) - y0 + 1
        kx = max(int(ax.max()), int(bx.max()), int(rx_a.max())) - x0 + 1
        if float(kx) * float(ky) < 2.0 ** 62:
            def pack(x, y):
                return (x - x0) * ky + (y - y0)
        else:  # coarser key (x only): marks a superset, which only costs tests
            def pack(x, y):
                return x
        rp = np.unique(pack(rx_a, ry_a))
        new_dirty = _member_sorted(rp, pack(ax, ay)) | _member_sorted(rp, pack(bx, by))
    else:
        new_dirty = np.zeros(len(ax), bool)
    return new_dirty


def _member_sorted(keys: np.ndarray, q: np.ndarray) -> np.ndarray:
    """(n,) bool: q[i] occurs in the sorted array keys (non-empty)."""
    i = np.searchsorted(keys, q)
    return keys[np.minimum(i, len(keys) - 1)] == q


@dataclass
class Arrangement:
    """A planar arrangement of non-crossing pieces with winding contributions.

    points: (nv,2) int64 vertices. piece_u, piece_v: (ne,) vertex indices (piece direction u -> v).
    contrib_piece, contrib_label, contrib_delta: sparse (k,) contributions: label's rings run along
    the piece (u -> v) delta times net.
    Half-edge h = 2 e runs u -> v, h = 2 e + 1 runs v -> u; the face on a half-edge's left is its cycle.
    nxt: (2 ne,) next half-edge of the same face (smallest clockwise turn); cycle: (2 ne,) cycle id.
    """

    points: np.ndarray
    piece_u: np.ndarray
    piece_v: np.ndarray
    contrib_piece: np.ndarray
    contrib_label: np.ndarray
    contrib_delta: np.ndarray
    nxt: np.ndarray = field(default=None)
    cycle: np.ndarray = field(default=None)
    n_cycles: int = 0
    rank: np.ndarray = field(default=None)  # angular rank of each half-edge around its origin
    component: np.ndarray = field(default=None)  # per vertex
    cl_start: np.ndarray = field(default=None)  # (n_cycles+1,) per cycle: its windings' range in cl_*
    cl_label: np.ndarray = field(default=None)  # labels with a non-zero winding, ascending per cycle
    cl_wind: np.ndarray = field(default=None)  # their winding numbers
    rounded: int = 0  # crossings snap-rounded to the grid (0: the arrangement is exact)
    rounded_labels: np.ndarray = field(default=None)  # per such crossing: the label of one of its segments

    @property
    def n_pieces(self) -> int:
        return len(self.piece_u)

    def covered(self) -> np.ndarray:
        """(n_cycles,) bool: some label winds around the face (non-zero rule)."""
        return np.diff(self.cl_start) > 0

    def cycle_label_dict(self, c: int) -> dict:
        """The non-zero windings of face (cycle) c: {label: winding}."""
        s0, s1 = int(self.cl_start[c]), int(self.cl_start[c + 1])
        return dict(zip(self.cl_label[s0:s1].tolist(), self.cl_wind[s0:s1].tolist()))

    def origin(self) -> np.ndarray:
        h = np.arange(2 * self.n_pieces)
        return np.where(h % 2 == 0, self.piece_u[h // 2], self.piece_v[h // 2])

    def target(self) -> np.ndarray:
        h = np.arange(2 * self.n_pieces)
        return np.where(h % 2 == 0, self.piece_v[h // 2], self.piece_u[h // 2])


def build_arrangement(seg: Segments, max_rounds: int = MAX_ROUNDS) -> Arrangement:
    """Cut the segments into non-crossing pieces, trace the faces and their windings."""
    rows = seg
    rounded = []
    dirty = None
    for _ in range(max_rounds):
        rows, inexact, dirty = _split_round(rows, dirty)
        rounded.append(inexact)
        if not len(inexact):
            break
    else:
        rows, inexact, dirty = _split_round(rows, dirty)
        if len(inexact):
            raise WalkError(f"snap rounding did not settle after {max_rounds + 1} rounds")
    # vertices and canonical pieces
    pts_all = np.concatenate([rows.a, rows.b])
    if len(pts_all) == 0:
        z = np.zeros(0, np.int64)
        arr = Arrangement(np.zeros((0, 2), np.int64), z, z, z, z, z)
        arr.nxt, arr.cycle, arr.rank, arr.component = z, z, z, z
        arr.cl_start, arr.cl_label, arr.cl_wind = np.zeros(1, np.int64), z, z
        return arr
    points, inv = unique_rows(pts_all)
    m = len(rows.a)
    ia, ib = inv[:m], inv[m:]
    u, v = np.minimum(ia, ib), np.maximum(ia, ib)
    sign = np.where(ia == u, 1, -1)
    nv = len(points)
    pkey = u * nv + v
    ukeys, pidx = np.unique(pkey, return_inverse=True)
    pidx = pidx.reshape(-1)
    # per (piece, label) net delta
    nl = int(rows.label.max()) + 1 if len(rows.label) else 1
    ckey = pidx * nl + rows.label
    ck, cinv = np.unique(ckey, return_inverse=True)
    delta = np.zeros(len(ck), np.int64)
    np.add.at(delta, cinv.reshape(-1), sign * rows.weight)
    nz = delta != 0
    ck, delta = ck[nz], delta[nz]
    cpiece, clabel = ck // nl, ck % nl
    # keep only pieces with some non-zero contribution
    used = np.unique(cpiece)
    remap = np.full(len(ukeys), -1, np.int64)
    remap[used] = np.arange(len(used))
    pu, pv = ukeys[used] // nv, ukeys[used] % nv
    # drop unused vertices
    vused = np.unique(np.concatenate([pu, pv]))
    vmap = np.full(nv, -1, np.int64)
    vmap[vused] = np.arange(len(vused))
    rl = np.concatenate(rounded)
    arr = Arrangement(points[vused], vmap[pu], vmap[pv], remap[cpiece], clabel, delta, rounded=len(rl),
                      rounded_labels=rl)
    _trace(arr)
    _windings(arr)
    return arr


def _angular_order(points, origin, target):
    """Half-edges sorted counter-clockwise around their origin (exact): order array, rank array."""
    d = points[target] - points[origin]
    dx, dy = d[:, 0], d[:, 1]
    half = _half(dx, dy)
    ang = np.arctan2(dy.astype(float), dx.astype(float))
    order = np.lexsort((ang, half, origin))
    # exact check of neighbours in the same half plane around the same origin
    o = origin[order]
    same = (o[1:] == o[:-1]) & (half[order][1:] == half[order][:-1])
    if same.any():
        k = np.flatnonzero(same)
        c = _cross(dx[order][k], dy[order][k], dx[order][k + 1], dy[order][k + 1])
        if np.any(c <= 0):
            # float angles misordered nearly parallel directions: sort those vertices exactly
            import functools

            bad = np.unique(o[k[c <= 0]])
            for vtx in bad:
                sl = np.flatnonzero(o == vtx)
                hs = list(order[sl])

                def cmp(h1, h2):
                    if half[h1] != half[h2]:
                        return -1 if half[h1] < half[h2] else 1
                    cr = int(dx[h1]) * int(dy[h2]) - int(dy[h1]) * int(dx[h2])
                    return -1 if cr > 0 else (1 if cr < 0 else 0)

                hs.sort(key=functools.cmp_to_key(cmp))
                order[sl] = hs
    rank = np.empty(len(order), np.int64)
    rank[order] = np.arange(len(order))
    return order, rank


def _trace(arr: Arrangement) -> None:
    """next(h) = the outgoing half-edge at h's target making the smallest clockwise turn."""
    ne = arr.n_pieces
    origin, target = arr.origin(), arr.target()
    order, rank = _angular_order(arr.points, origin, target)
    o_sorted = origin[order]
    nv = len(arr.points)
    start = np.searchsorted(o_sorted, np.arange(nv), side="left")
    end = np.searchsorted(o_sorted, np.arange(nv), side="right")
    twin = np.arange(2 * ne) ^ 1
    r = rank[twin]  # position of twin in the sorted list (its origin = target of h)
    vt = target
    prev = np.where(r == start[vt], end[vt] - 1, r - 1)  # predecessor = next clockwise
    nxt = order[prev]
    n_c, cyc = perm_cycles(nxt)
    arr.nxt, arr.cycle, arr.n_cycles, arr.rank = nxt, cyc.astype(np.int64), int(n_c), rank
    n_comp, comp = components(nv, arr.piece_u, arr.piece_v)
    arr.component = comp


def expand(starts: np.ndarray, ends: np.ndarray):
    """For ranges starts[i]:ends[i]: (range index, position) of every element, in order."""
    cnt = ends - starts
    owner = np.repeat(np.arange(len(starts)), cnt)
    pos = np.arange(int(cnt.sum())) - np.repeat(np.cumsum(cnt) - cnt, cnt) + starts[owner]
    return owner, pos


def _sum_pairs(key: np.ndarray, val: np.ndarray):
    """(unique keys ascending, summed values), entries summing to zero dropped."""
    uk, inv = np.unique(key, return_inverse=True)
    tot = np.zeros(len(uk), np.int64)
    np.add.at(tot, inv.reshape(-1), val)
    nz = tot != 0
    return uk[nz], tot[nz]


def _windings(arr: Arrangement) -> None:
    """Winding vector of every cycle: from each component's outer cycle across pieces (BFS).

    Sets arr.cl_start (nc+1,), arr.cl_label, arr.cl_wind: the non-zero windings of cycle c are
    cl_label[cl_start[c]:cl_start[c+1]] (ascending) with cl_wind. Breadth-first over the faces of
    each component, level by level: the winding on the far side of a piece is the near side's plus
    the piece's contributions (the same whichever piece is crossed: the rings are closed).
    """
    ne, nc = arr.n_pieces, arr.n_cycles
    z = np.zeros(0, np.int64)
    if ne == 0:
        arr.cl_start, arr.cl_label, arr.cl_wind = np.zeros(1, np.int64), z, z.copy()
        return
    origin = arr.origin()
    pts = arr.points
    comp_v = arr.component
    n_comp = int(comp_v.max()) + 1
    rv, outer_cycle = _outer_cycles(arr, origin, n_comp)
    cstart = np.searchsorted(arr.contrib_piece, np.arange(ne + 1))
    # windings of outer cycles: point-in-polygon of r against the other components that hold it
    ow_c, ow_l, ow_w = _outer_windings(arr, pts, comp_v, n_comp, rv, cstart)
    nl = int(max(arr.contrib_label.max(), 0)) + 1
    # per component outer winding, keyed root cycle * nl + label
    oc, ol, owv = np.concatenate(ow_c), np.concatenate(ow_l), np.concatenate(ow_w)
    rk, rw = _sum_pairs(outer_cycle[oc] * nl + ol, owv)
    bfs, pred, h_tree, level_bounds = _cycle_tree(arr, n_comp, outer_cycle)
    out_c, out_l, out_w = [], [], []
    cur_c = rk // nl
    cur_l = rk % nl
    cur_w = rw
    out_c.append(cur_c), out_l.append(cur_l), out_w.append(cur_w)
    for L in range(2, len(level_bounds)):
        ch = bfs[level_bounds[L - 1]:level_bounds[L]]
        p = pred[ch]
        # parents' pairs (cur_* sorted by cycle)
        s0 = np.searchsorted(cur_c, p, side="left")
        s1 = np.searchsorted(cur_c, p, side="right")
        ow, pos = expand(s0, s1)
        h = h_tree[ch]
        t = h ^ 1
        sgn = np.where(t % 2 == 0, 1, -1)
        cw, cpos = expand(cstart[h >> 1], cstart[(h >> 1) + 1])
        key = np.concatenate([ch[ow] * nl + cur_l[pos], ch[cw] * nl + arr.contrib_label[cpos]])
        val = np.concatenate([cur_w[pos], sgn[cw] * arr.contrib_delta[cpos]])
        k2, w2 = _sum_pairs(key, val)
        cur_c, cur_l, cur_w = k2 // nl, k2 % nl, w2
        out_c.append(cur_c), out_l.append(cur_l), out_w.append(cur_w)
    allk = np.concatenate(out_c) * nl + np.concatenate(out_l)
    allw = np.concatenate(out_w)
    srt = np.argsort(allk, kind="stable")
    allk, allw = allk[srt], allw[srt]
    arr.cl_label = allk % nl
    arr.cl_wind = allw
    arr.cl_start = np.searchsorted(allk // nl, np.arange(nc + 1))


def _outer_cycles(arr: Arrangement, origin: np.ndarray, n_comp: int):
    """Per component: its rightmost (max x, then max y) vertex r (n_comp,) and its outer cycle
    (n_comp,): the cycle of the outgoing half-edge at r whose left sector contains +x."""
    ne = arr.n_pieces
    pts = arr.points
    comp_v = arr.component
    # rightmost (max x, then max y) vertex of each component
    order = np.lexsort((pts[:, 1], pts[:, 0], comp_v))
    last = np.searchsorted(comp_v[order], np.arange(n_comp), side="right") - 1
    rv = order[last]
    # the outer cycle passes r on the outgoing half-edge whose left sector contains +x:
    # the last (by angle) outgoing half-edge with angle in (-pi, 0], else the last one
    target = arr.target()
    d = pts[target] - pts[origin]
    ang_pos = (d[:, 1] > 0) | ((d[:, 1] == 0) & (d[:, 0] < 0))  # angle in (0, pi]
    hs_by_rank = np.empty(2 * ne, np.int64)
    hs_by_rank[arr.rank] = np.arange(2 * ne)
    o_sorted = origin[hs_by_rank]
    start = np.searchsorted(o_sorted, rv, side="left")
    end = np.searchsorted(o_sorted, rv, side="right")
    neg_sorted = ~ang_pos[hs_by_rank]
    cneg = np.concatenate([[0], np.cumsum(neg_sorted)])
    has_neg = cneg[end] > cneg[start]
    # position of the last negative entry in [start, end): the largest i < end with cneg[i+1] == cneg[end]
    last_neg = np.searchsorted(cneg, cneg[end], side="left") - 1
    pick = np.where(has_neg, last_neg, end - 1)
    outer_cycle = arr.cycle[hs_by_rank[pick]]
    return rv, outer_cycle


def _outer_windings(arr: Arrangement, pts, comp_v, n_comp: int, rv, cstart):
    """The windings of the components' outer cycles: point-in-polygon of each component's r
    against the pieces of every other component whose box holds it (all pairs at once, in chunks).
    Returns lists of (cycle's component, label, winding) arrays to concatenate."""
    z = np.zeros(0, np.int64)
    comp_piece = comp_v[arr.piece_u]
    lo = np.full((n_comp, 2), np.iinfo(np.int64).max)
    hi = np.full((n_comp, 2), np.iinfo(np.int64).min)
    np.minimum.at(lo, comp_v, pts)
    np.maximum.at(hi, comp_v, pts)
    ow_c, ow_l, ow_w = [z], [z], [z]
    if n_comp > 1:
        ci, cj = box_pairs(lo, hi)
        po = np.argsort(comp_piece, kind="stable")
        bounds = np.searchsorted(comp_piece[po], np.arange(n_comp + 1))
        X, Y = [], []
        for x, y in ((ci, cj), (cj, ci)):
            # x's r strictly inside y's box
            r = pts[rv[x]]
            ins = np.all(r > lo[y], axis=1) & np.all(r < hi[y], axis=1)
            X.append(x[ins])
            Y.append(y[ins])
        X, Y = np.concatenate(X), np.concatenate(Y)
        # point-in-polygon of each x's r against the pieces of y, all pairs at once (in chunks)
        size = bounds[Y + 1] - bounds[Y]
        ends = np.cumsum(size)
        c0 = 0
        while c0 < len(X):
            c1 = int(np.searchsorted(ends, (ends[c0 - 1] if c0 else 0) + (1 << 21), side="right"))
            c1 = max(c1, c0 + 1)
            Xc, Yc = X[c0:c1], Y[c0:c1]
            own, ppos = expand(bounds[Yc], bounds[Yc + 1])
            pieces = po[ppos]
            pt = pts[rv[Xc[own]]]
            a = pts[arr.piece_u[pieces]]
            b = pts[arr.piece_v[pieces]]
            px, py = pt[:, 0], pt[:, 1]
            o = (b[:, 0] - a[:, 0]) * (py - a[:, 1]) - (b[:, 1] - a[:, 1]) * (px - a[:, 0])
            up = (a[:, 1] <= py) & (b[:, 1] > py) & (o > 0)
            down = (b[:, 1] <= py) & (a[:, 1] > py) & (o < 0)
            sgn = up.astype(np.int64) - down.astype(np.int64)  # winding of the piece as u -> v
            hit = np.flatnonzero(sgn)
            cw, cpos = expand(cstart[pieces[hit]], cstart[pieces[hit] + 1])
            ow_c.append(Xc[own[hit]][cw])
            ow_l.append(arr.contrib_label[cpos])
            ow_w.append(arr.contrib_delta[cpos] * sgn[hit][cw])
            c0 = c1
    return ow_c, ow_l, ow_w


def _cycle_tree(arr: Arrangement, n_comp: int, outer_cycle: np.ndarray):
    """The BFS tree over the cycles (node nc: a super root joined to every outer cycle, then
    across pieces). Returns (bfs order without the root (nc,), predecessors (nc+1,), per cycle the
    half-edge from its parent (nc,), bounds of the levels in the BFS order)."""
    ne, nc = arr.n_pieces, arr.n_cycles
    cyc = arr.cycle
    h_all = np.arange(2 * ne)
    rows = np.concatenate([cyc, np.full(n_comp, nc, np.int64)])
    cols = np.concatenate([cyc[h_all ^ 1], outer_cycle])
    g = coo_matrix((np.ones(len(rows)), (rows, cols)), shape=(nc + 1, nc + 1)).tocsr()
    bfs, pred = breadth_first_order(g, nc, directed=True, return_predecessors=True)
    bfs, pred = bfs.astype(np.int64), pred.astype(np.int64)
    bfs = bfs[1:]  # without the super root
    # half-edge from parent to child: any h with cycle[h] = parent, cycle[h ^ 1] = child
    ekey = cyc * (nc + 1) + cyc[h_all ^ 1]
    eord = np.argsort(ekey, kind="stable")
    par = pred[bfs]
    child = bfs[par != nc]
    hpos = np.searchsorted(ekey[eord], pred[child] * (nc + 1) + child)
    h_tree = np.full(nc, -1, np.int64)
    h_tree[child] = eord[hpos]
    # levels: contiguous blocks of the BFS order; parents' positions are non-decreasing
    where = np.empty(nc + 1, np.int64)
    where[nc] = -1
    where[bfs] = np.arange(len(bfs))
    posp = where[par]
    level_bounds = [0, int(np.searchsorted(posp, 0, side="left"))]
    while level_bounds[-1] < len(bfs):
        level_bounds.append(int(np.searchsorted(posp, level_bounds[-1], side="left")))
    return bfs, pred, h_tree, level_bounds


# ------------------------------------------------------------------------------------------------
# boundary loops of a selection of faces
# ------------------------------------------------------------------------------------------------

def boundary_loops(arr: Arrangement, hs: np.ndarray, g: np.ndarray) -> list[tuple[int, np.ndarray]]:
    """Walk the boundaries of face selections.

    hs, g: (k,) int64 pairs: half-edge hs[i] bounds selection g[i] (the face on its left is in the
    selection, the face on its right is not); a half-edge may bound several selections.
    Returns [(selection, half-edge indices in walking order)], each loop simple (loops touching at
    a vertex are split there: the walk takes the smallest clockwise turn), region on the left.
    """
    sel, start, order = boundary_loops_flat(arr, hs, g)
    return [(int(sel[k]), order[start[k]:start[k + 1]]) for k in range(len(sel))]


def boundary_loops_flat(arr: Arrangement, hs: np.ndarray, g: np.ndarray):
    """:func:`boundary_loops` as arrays: (selection (L,), start (L+1,), half-edges (k,)).

    Loop i is half-edges[start[i]:start[i+1]] in walking order, from its first entry in
    (selection, origin, angular rank) order.
    """
    hs = np.asarray(hs, np.int64)
    g = np.asarray(g, np.int64)
    z = np.zeros(0, np.int64)
    if len(hs) == 0:
        return z, np.zeros(1, np.int64), z
    origin, target = arr.origin(), arr.target()
    # entries sorted by (selection, origin vertex, angular rank)
    nv = len(arr.points) + 1
    big = 2 * arr.n_pieces + 1
    comb_all = (g * nv + origin[hs]) * big + arr.rank[hs]
    srt = np.argsort(comb_all, kind="stable")
    hs, g = hs[srt], g[srt]
    comb = comb_all[srt]
    if np.any(np.diff(comb) == 0):
        raise WalkError("a half-edge bounds the same selection twice")
    # next of entry i: in block (g, target), the last rank below rank(twin), cyclic
    tv = target[hs]
    base = (g * nv + tv) * big
    blk_lo = np.searchsorted(comb, base, side="left")
    blk_hi = np.searchsorted(comb, base + big, side="left")
    if np.any(blk_hi <= blk_lo):
        raise WalkError("open boundary: a boundary piece ends where no boundary piece leaves")
    pos = np.searchsorted(comb, base + arr.rank[hs ^ 1], side="left") - 1
    nxt = np.where(pos < blk_lo, blk_hi - 1, pos)
    n = len(hs)
    if np.unique(nxt).size != n:
        raise WalkError("boundary walk is not a set of loops (a vertex is entered more than left)")
    n_l, lab = perm_cycles(nxt)
    # nxt is a permutation whose cycles are the loops; each loop starts at its smallest entry.
    # Position along the loop by pointer jumping backwards to the start (list ranking).
    k0 = np.full(n_l, n, np.int64)
    np.minimum.at(k0, lab, np.arange(n))
    is_start = np.zeros(n, bool)
    is_start[k0] = True
    prv = np.empty(n, np.int64)
    prv[nxt] = np.arange(n)
    prv[k0] = k0
    d = np.where(is_start, 0, 1)
    p = prv
    while True:
        pp = p[p]
        if np.array_equal(pp, p):
            break
        d = d + d[p]
        p = pp
    size = np.bincount(lab, minlength=n_l)
    start = np.concatenate([[0], np.cumsum(size)])
    out = np.empty(n, np.int64)
    out[start[lab] + d] = hs
    return g[k0], start, out


def loop_area2(points: np.ndarray) -> int:
    """Twice the signed area of an integer loop (n,2), exact (int64 when it cannot overflow)."""
    p = points[:, :2] - points[:, :2].min(axis=0)
    ext = int(p.max()) if len(p) else 0
    if ext < (1 << 26) and len(p) < (1 << 10):
        x, y = p[:, 0], p[:, 1]
        return int(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))
    x = p[:, 0].astype(object)
    y = p[:, 1].astype(object)
    return int(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))


def contains_doubled(loop: np.ndarray, px2: int, py2: int) -> int:
    """Winding number of the point (px2/2, py2/2) in the integer loop (n,2); point not on the loop."""
    a = loop * 2
    b = np.roll(a, -1, axis=0)
    o = (b[:, 0] - a[:, 0]) * (py2 - a[:, 1]) - (b[:, 1] - a[:, 1]) * (px2 - a[:, 0])
    up = (a[:, 1] <= py2) & (b[:, 1] > py2) & (o > 0)
    down = (b[:, 1] <= py2) & (a[:, 1] > py2) & (o < 0)
    return int(up.sum() - down.sum())


def split_pinched(loop: np.ndarray) -> list[np.ndarray]:
    """Split a loop that passes a vertex more than once into simple loops (n,d int, any d).

    The smallest-clockwise-turn walk keeps a region's sectors together, so a hole touching its
    outer loop at a vertex comes out as one loop through that vertex twice; OpenCASCADE wants
    the outer loop and the hole as two wires (a self-touching wire makes an invalid face).
    """
    keys = [tuple(r) for r in loop.tolist()]
    if len(set(keys)) == len(keys):
        return [loop]
    out, stack, seen = [], [], {}
    for i, k in enumerate(keys):
        j = seen.get(k)
        if j is not None:
            sub = stack[j:]
            out.append(loop[np.asarray(sub)])
            for q in sub[1:]:
                del seen[keys[q]]
            stack = stack[:j + 1]
        else:
            seen[k] = len(stack)
            stack.append(i)
    out.append(loop[np.asarray(stack)])
    return [lp for lp in out if len(lp) >= 3]


def assemble_indices(loops: list[np.ndarray]) -> list[tuple[int, list[int]]]:
    """Group simple integer loops (region on the left) into polygons: [(outer index, [hole indices])].

    Outer loops have positive area, holes negative; each hole goes to the smallest outer loop
    around it (exact, on a doubled grid). Zero-area loops are left out.
    """
    outers, holes = [], []
    for k, lp in enumerate(loops):
        a2 = loop_area2(lp)
        if a2 > 0:
            outers.append((k, a2))
        elif a2 < 0:
            holes.append(k)
    result = [(k, []) for k, _ in outers]
    if not holes:
        return result
    olo = np.array([loops[k].min(axis=0) for k, _ in outers]).reshape(-1, 2)
    ohi = np.array([loops[k].max(axis=0) for k, _ in outers]).reshape(-1, 2)
    for hk in holes:
        h = loops[hk]
        px2, py2 = int(h[0, 0] + h[1, 0]), int(h[0, 1] + h[1, 1])  # an edge midpoint, doubled
        cand = np.flatnonzero((2 * olo[:, 0] <= px2) & (px2 <= 2 * ohi[:, 0])
                              & (2 * olo[:, 1] <= py2) & (py2 <= 2 * ohi[:, 1]))
        best, best_area = -1, None
        for i in cand.tolist():
            k, a2 = outers[i]
            if (best_area is None or a2 < best_area) and contains_doubled(loops[k], px2, py2) != 0:
                best, best_area = i, a2
        if best < 0:
            raise WalkError("a hole loop lies in no outer loop")
        result[best][1].append(hk)
    return result


def assemble_polygons(loops: list[np.ndarray]) -> list[tuple[np.ndarray, list[np.ndarray]]]:
    """Like :func:`assemble_indices`, returning the loops themselves: [(outer CCW, [holes CW])]."""
    return [(loops[o], [loops[h] for h in hs]) for o, hs in assemble_indices(loops)]


# ------------------------------------------------------------------------------------------------
# the public 2D union
# ------------------------------------------------------------------------------------------------

@dataclass
class Union2D:
    """The boundary of a 2D union, in metres.

    polygons: [(outer (n,2) CCW, [holes (k,2) CW])], one per connected piece of the union's
    interior (pieces touching at a vertex are separate polygons).
    open_chains: indices of input chains left out because they are open.
    """

    polygons: list[tuple[np.ndarray, list[np.ndarray]]]
    open_chains: list[int]

    @property
    def area(self) -> float:
        from cityseam.core.geometry import ring_area

        return sum(ring_area(o) + sum(ring_area(h) for h in hs) for o, hs in self.polygons)


def union_polygons(polygons, tol: Tolerances, with_holes: bool = True,
                   closed: Optional[list[bool]] = None) -> Union2D:
    """Boundary of the union of polygons by the 2D walk.

    polygons: a list whose items are rings ((n,2) arrays, metres; a repeated first vertex is
    dropped) or (shell, [holes]) tuples. closed: per item, False marks an open polychain (it is
    reported in ``open_chains`` and bounds nothing). with_holes=False returns outer loops only.
    Raises WalkError when snap rounding does not settle.
    """
    rings, labels, open_chains = [], [], []
    for k, item in enumerate(polygons):
        if closed is not None and not closed[k]:
            open_chains.append(k)
            continue
        parts = [item[0], *item[1]] if isinstance(item, tuple) else [item]
        for r in parts:
            g = to_grid(np.asarray(r, float)[:, :2], tol)
            if len(g) > 1 and np.array_equal(g[0], g[-1]):
                g = g[:-1]
            rings.append(g)
            labels.append(k)
    arr = build_arrangement(Segments.from_rings(rings, labels))
    if arr.n_pieces == 0:
        return Union2D([], open_chains)
    inside = arr.covered()
    hin = inside[arr.cycle]
    hout = inside[arr.cycle[np.arange(2 * arr.n_pieces) ^ 1]]
    hs = np.flatnonzero(hin & ~hout)
    loops = boundary_loops(arr, hs, np.zeros(len(hs), np.int64))
    origin = arr.origin()
    int_loops = [arr.points[origin[hs]] for _, hs in loops]
    polys = assemble_polygons([simplify_loop(q) for lp in int_loops for q in split_pinched(lp)])
    out = []
    for o, hs in polys:
        if not with_holes:
            hs = []
        out.append((from_grid(o, tol), [from_grid(h, tol) for h in hs]))
    out.sort(key=lambda p: (-p[0][:, 0].max(), -p[0][:, 1].max()))
    return Union2D(out, open_chains)


def simplify_loop(loop: np.ndarray) -> np.ndarray:
    """Drop vertices where a loop (n,2 int) goes straight on (exact)."""
    lp = loop
    while len(lp) > 3:
        p, nx = np.roll(lp, 1, axis=0), np.roll(lp, -1, axis=0)
        c = _cross(lp[:, 0] - p[:, 0], lp[:, 1] - p[:, 1], nx[:, 0] - lp[:, 0], nx[:, 1] - lp[:, 1])
        dot = (lp[:, 0] - p[:, 0]) * (nx[:, 0] - lp[:, 0]) + (lp[:, 1] - p[:, 1]) * (nx[:, 1] - lp[:, 1])
        straight = (c == 0) & (dot > 0)
        if not straight.any():
            break
        lp = lp[~straight]
    return lp
