"""The curves: the straight edges shared by the domains, and their discretisation (step 2 of
:mod:`cityseam.surface.build`).

Every polyhedron edge and every terrain-boundary edge is one curve, shared by the one or two domains
on its sides and discretised once, graded by the size field (:mod:`cityseam.surface.sizing`), so
the meshes on both sides of a curve meet point for point. Points: the growing global vertex table;
Edges: the placement's loops, which become the Curves.

Shapes: points (n,3) float64 in the local frame (m); curve parameters t in [0, 1].
"""
from __future__ import annotations

from itertools import chain
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from cityseam.surface.sizing import SizeField


_NO_T = np.zeros(0)


_NO_IDS = np.zeros(0, dtype=np.int64)


_NO_T.flags.writeable = _NO_IDS.flags.writeable = False  # shared by every curve without inner points


class Curve:
    """A straight edge shared by one or two domains, discretised by parameters t in [0, 1].

    a, b: global vertex ids of the ends; on_ground: a seam or the terrain boundary (z of inner
    points = ground(xy)); t: inner parameters, sorted; ids: their global ids. (A plain class with
    slots: a city makes one per outline and face edge, and their construction showed in profiles.)
    A curve of a :class:`Curves` set that discretise gave points reads t and ids from the set's
    tables when they are first asked for (Boston: 370,000 curves, whose pairs of slices the
    common path never needs); setting them detaches it from the tables."""

    __slots__ = ("a", "b", "on_ground", "_t", "_ids", "_set", "_k")

    def __init__(self, a: int, b: int, on_ground: bool, t: np.ndarray = _NO_T, ids: np.ndarray = _NO_IDS):
        self.a, self.b, self.on_ground, self._t, self._ids, self._set = a, b, on_ground, t, ids, None

    def _take(self) -> None:  # detached: its own arrays hold its points from now on
        cs, k, self._set = self._set, self._k, None
        self._t, self._ids = cs.points_of(k)
        cs.dirty[k] = True

    def _tabled(slot: str) -> property:  # an attribute read from the tables until it is detached
        def get(self) -> np.ndarray:
            if self._set is not None:
                self._take()
            return getattr(self, slot)

        def put(self, value) -> None:
            if self._set is not None:
                self._take()
            setattr(self, slot, value)

        return property(get, put)

    t, ids = _tabled("_t"), _tabled("_ids")
    del _tabled


class Curves:
    """The curves as arrays: ends a, b and ground flags (k,) each, and the points discretise gave
    them as tables: curve k's inner points are the ids first[k] .. first[k] + n_ids[k] - 1 at
    parameters t_flat[chunk[k]][t_at[k]:][:n_ids[k]], unless dirty[k] (not given by set_points,
    or its t or ids asked for or set since: its Curve's own arrays hold them). curves[k] is curve
    k as a :class:`Curve`, made when first asked for (Boston has 515,000 curves; the common path
    asks for none of them)."""

    def __init__(self, a, b, on_ground):
        self.a = np.asarray(a, dtype=np.int64)
        self.b = np.asarray(b, dtype=np.int64)
        self.on_ground = np.asarray(on_ground, dtype=bool)
        n = len(self.a)
        self.n_ids = np.zeros(n, dtype=np.int64)
        self.first = np.zeros(n, dtype=np.int64)
        self.t_at = np.zeros(n, dtype=np.int64)
        self.chunk = np.zeros(n, dtype=np.int64)
        self.dirty = np.ones(n, dtype=bool)  # until set_points: the curves' own (empty) arrays
        self.t_flat: list[np.ndarray] = []
        self._made: dict[int, Curve] = {}

    def __len__(self) -> int:
        return len(self.a)

    def __getitem__(self, k) -> Curve:
        k = int(k)
        c = self._made.get(k)
        if c is None:
            if not -len(self.a) <= k < len(self.a):
                raise IndexError(f"curve {k} of {len(self.a)}")
            k %= len(self.a)
            c = self._made[k] = Curve(int(self.a[k]), int(self.b[k]), bool(self.on_ground[k]))
            if not self.dirty[k]:
                c._set, c._k = self, k
        return c

    def __iter__(self):
        return (self[k] for k in range(len(self)))

    def set_points(self, idx: np.ndarray, n: np.ndarray, t: np.ndarray, first: int) -> None:
        """Curves idx get n[i] inner points each, at the parameters t (concatenated, curve after
        curve), numbered consecutively from first (Points.add)."""
        self.t_flat.append(t)
        self.n_ids[idx] = n
        self.t_at[idx] = np.cumsum(n) - n
        self.first[idx] = first + self.t_at[idx]
        self.chunk[idx] = len(self.t_flat) - 1
        self.dirty[idx] = False
        for k in set(self._made).intersection(idx.tolist()):  # curves made already read the tables
            self._made[k]._set, self._made[k]._k = self, k

    def points_of(self, k: int) -> tuple[np.ndarray, np.ndarray]:
        """(t, ids) of curve k from the tables."""
        n, at = int(self.n_ids[k]), int(self.t_at[k])
        return self.t_flat[int(self.chunk[k])][at:at + n], np.arange(self.first[k], self.first[k] + n, dtype=np.int64)


def runs(start: np.ndarray, n: np.ndarray) -> np.ndarray:
    """The positions start[i], start[i] + 1, ..., start[i] + n[i] - 1 of every run i, concatenated."""
    n = np.asarray(n, dtype=np.int64)
    return np.repeat(np.asarray(start, dtype=np.int64) - (np.cumsum(n) - n), n) + np.arange(int(n.sum()))


def inner_ids(curves: Curves, sel: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(number of inner points (k,), their ids, concatenated curve after curve) of the curves sel:
    from the set's tables (each curve's ids consecutive) and the own arrays of its dirty curves."""
    sel = np.asarray(sel, dtype=np.int64)
    n_ids, id0 = curves.n_ids[sel], curves.first[sel]
    own = np.flatnonzero(curves.dirty[sel])  # positions in sel
    objs = [curves[c] for c in sel[own].tolist()]
    if len(own):
        n_ids = n_ids.copy()
        n_ids[own] = [len(c.ids) for c in objs]
    ids = runs(id0, n_ids)
    if len(own):
        ids[runs((np.cumsum(n_ids) - n_ids)[own], n_ids[own])] = \
            np.concatenate([c.ids for c in objs] + [np.zeros(0, dtype=np.int64)], dtype=np.int64)
    return n_ids, ids


def curve_ends(curves: Curves, idx=None) -> tuple[np.ndarray, np.ndarray]:
    """(a, b) (k,) of the curves idx (all when None)."""
    return (curves.a, curves.b) if idx is None else (curves.a[idx], curves.b[idx])


class Points:
    """The growing global vertex table."""

    def __init__(self):
        self.chunks: list[np.ndarray] = []
        self.n = 0

    def add(self, p: np.ndarray) -> np.ndarray:
        p = np.asarray(p, dtype=float).reshape(-1, 3)
        ids = np.arange(self.n, self.n + len(p), dtype=np.int64)
        self.chunks.append(p)
        self.n += len(p)
        return ids

    def array(self) -> np.ndarray:
        return np.concatenate(self.chunks) if self.chunks else np.zeros((0, 3))


class Edges:
    """The edges named by the placement's loops, in order. Each undirected edge becomes one curve,
    numbered by first appearance; a curve is on the ground when any of its edges is."""

    def __init__(self):
        self.a: list[int] = []
        self.b: list[int] = []
        self.ground: list[range] = []  # the positions of the edges on the ground
        self.curve_of: np.ndarray = None  # each edge's curve (to_curves)

    def add(self, a: list, b: list, on_ground: bool) -> range:
        """Edges a[i] -> b[i]; returns their positions (a loop is a list of such ranges)."""
        start = len(self.a)
        self.a += a
        self.b += b
        if on_ground:
            self.ground.append(range(start, len(self.a)))
        return range(start, len(self.a))

    def add_loops(self, loops: list) -> list:
        """Closed loops of vertex ids, off the ground: their edges' ranges, a list per loop."""
        a, b, out = self.a, self.b, []
        for g in loops:
            start = len(a)
            a += g
            b += g[1:] + g[:1]
            out.append([range(start, len(a))])
        return out

    def to_curves(self, n_points: int, domains: list) -> Curves:
        """The curves; replaces the domains' loops (lists of edge ranges) by lists of (curve, forward)."""
        a, b = np.array(self.a, dtype=np.int64), np.array(self.b, dtype=np.int64)
        lo, hi = np.minimum(a, b), np.maximum(a, b)
        _, first, inv = np.unique(lo * n_points + hi, return_index=True, return_inverse=True)
        order = np.argsort(first)
        rank = np.zeros(len(first), dtype=np.int64)
        rank[order] = np.arange(len(first))
        ci = rank[inv.reshape(-1)]
        self.curve_of = ci  # each edge's curve
        ground = np.zeros(len(first), dtype=bool)
        on = np.zeros(len(a), dtype=bool)
        for r in self.ground:
            on[r.start:r.stop] = True
        ground[ci[on]] = True
        refs = list(zip(ci.tolist(), (a == lo).tolist()))
        for dom in domains:  # most loops are one range (a face's loop): one list slice
            dom.loops = [refs[loop[0].start:loop[0].stop] if len(loop) == 1 else
                         list(chain.from_iterable(refs[r.start:r.stop] for r in loop)) for loop in dom.loops]
        return Curves(lo[first[order]], hi[first[order]], ground)


def make_curves(edges: Edges, n_points: int, domains: list, face_edges: list) -> tuple[Curves, list, tuple]:
    """The curves of the placement's edges (over n_points points; the domains' loops become lists of
    (curve, forward)), the seam curves (the terrain's inner loops, domains[0].loops[1]) and each face
    domain's curves in loop order (its edges face_edges[k] = (first, end) are consecutive): one flat
    array and the counts."""
    curves = edges.to_curves(n_points, domains)
    seam_curves = [c for c, _ in domains[0].loops[1]]
    e0, e1 = np.array(face_edges, dtype=np.int64).reshape(-1, 2).T
    return curves, seam_curves, (edges.curve_of[runs(e0, e1 - e0)], e1 - e0)


def curves_xyz(cs: list[Curve], X: np.ndarray, ts: list[np.ndarray], ground) -> np.ndarray:
    """(k,3) points at parameters ts[i] on curves cs[i], concatenated (on ground curves: xy
    interpolated, z from the ground, sampled once for all of them)."""
    cnt = [len(t) for t in ts]
    t = np.concatenate([np.asarray(t, float) for t in ts]) if ts else np.zeros(0)
    a, b = (np.repeat([getattr(c, end) for c in cs], cnt).astype(np.int64) for end in ("a", "b"))
    return _points_on(X, a, b, np.repeat([c.on_ground for c in cs], cnt).astype(bool), t, ground)


def _points_on(X, a, b, on_ground, t, ground) -> np.ndarray:
    """Points (k,3) at parameters t (k,) on the segments X[a]-X[b] (z from the ground where on_ground)."""
    t = t[:, None]
    p = X[a] * (1 - t) + X[b] * t
    if on_ground.any():
        p[on_ground, 2] = ground.sample(p[on_ground, :2])
    return p


def discretise(curves: Curves, X, P: Points, ground, size: SizeField, h_end: np.ndarray = None, idx=None):
    """Graded inner points on every curve: ~ one piece per h(s) of arc, equidistributed. Returns
    (h at the points X (the curves' ends), h at the points added, in the order of their ids), which
    mesh_domains then needs not ask for again; h_end: the first when known (from an earlier call on other
    curves with the same X). The added points' sizes are the samples' h, linear between them (the
    model the pieces were counted with, within the samples' fineness of the field). idx: the
    curves of the :class:`Curves` set ``curves`` to discretise (None: all); its tables get the
    points."""
    if h_end is None:
        h_end = size(X)  # every curve end is a point of X: h once per point, not once per curve end
    idx = np.arange(len(curves)) if idx is None else np.asarray(idx, dtype=np.int64)
    if not len(idx):
        return h_end, np.zeros(0)
    a, b, on_ground = curves.a[idx], curves.b[idx], curves.on_ground[idx]
    A, B = X[a], X[b]
    L = np.linalg.norm(B - A, axis=1)
    s, h, off, cid = curve_samples(L, h_end[a], h_end[b], A, B, size)
    # pieces per curve = the integral of L/h over t, with h linear between samples (exact for
    # a cone of the field), all curves at once: one running integral over the concatenated
    # samples, restarted at each curve's first sample
    h = np.maximum(h, 1e-9)
    h0, h1 = h[:-1], h[1:]
    dh = h1 - h0
    curved = np.abs(dh) > 1e-6 * h0
    inc = np.zeros(len(s))
    inc[1:] = L[cid[1:]] * np.diff(s) * np.where(curved, np.log(h1 / h0) / np.where(curved, dh, 1.0), 2.0 / (h0 + h1))
    inc[off[:-1]] = 0.0
    cum = np.cumsum(inc)
    base = cum[off[:-1]]
    total = cum[off[1:] - 1] - base
    n = np.maximum(1, np.round(total)).astype(np.int64)
    k_of = np.repeat(np.arange(len(a)), n - 1)
    j = np.arange(int((n - 1).sum())) - np.repeat(np.cumsum(n - 1) - (n - 1), n - 1) + 1
    target = base[k_of] + j * total[k_of] / n[k_of]
    # cum is non-decreasing over the concatenation (each curve starts at its predecessor's end)
    pos = np.searchsorted(cum, target, side="right") - 1
    pos = np.clip(pos, off[k_of], off[k_of + 1] - 2)
    # within its interval, where the integral of L/h (h linear) reaches the target: exact
    ds, ha, dh, Lk = s[pos + 1] - s[pos], h[pos], h[pos + 1] - h[pos], L[k_of]
    r = np.maximum(target - cum[pos], 0.0)
    bent = np.abs(dh) > 1e-6 * ha
    x = np.where(bent, ds * ha / np.where(bent, dh, 1.0) * np.expm1(r * dh / (Lk * np.maximum(ds, 1e-300))),
                 r * ha / Lk)
    x = np.clip(x, 0.0, ds)
    tt = s[pos] + x
    h_new = ha + dh * (x / np.maximum(ds, 1e-300))
    ids = P.add(_points_on(X, a[k_of], b[k_of], on_ground[k_of], tt, ground))
    curves.set_points(idx, n - 1, tt, int(ids[0]) if len(ids) else P.n)  # consecutive ids, curve after curve
    return h_end, h_new


def curve_samples(L, h_a, h_b, A, B, size, fine=2.0, max_split=16, rounds=64):
    """Samples along every curve A[c]-B[c] (length L[c]) at which h is known, fine enough that
    each interval is at most ``fine`` x a lower bound of h on it: since h is grading-Lipschitz,
    min(h_j, h_j+1) - grading x half the interval (never below the field's smallest weight) is one.
    Within an interval h then varies by at most 2 gradings (60 %), and the integral of 1/h, h linear
    between samples (a cone of the field is nearly linear along a line a few sizes from its apex),
    is within 0.7 % on average: on Boston's building faces, against samples 10 x finer, 1.8 % of
    the curves get one piece more or less (1.7 % with fine = 1, which takes 60 % more samples).
    From the ends (s = 0, 1: the ends' points, bit for bit, with their sizes h_a, h_b), rounds split
    the intervals that are not fine enough into up to ``max_split`` pieces, each about ``fine`` x
    the smaller of their end sizes: samples only where h is small or dips, about one per piece of
    the discretisation. Returns (s, h, off (C+1,), curve), sorted by curve, then s."""
    C = len(L)
    g, floor = size.grading, size.hfloor
    cur = np.arange(C)
    s0, s1, h0, h1 = np.zeros(C), np.ones(C), np.asarray(h_a, float), np.asarray(h_b, float)
    S, H, K = [s0, s1], [h0, h1], [cur, cur]
    for _ in range(rounds):
        gap = L[cur] * (s1 - s0)
        hm = np.minimum(h0, h1)
        split = gap > fine * np.maximum(hm - 0.5 * g * gap, floor)
        split &= gap > 1e-9 * np.maximum(L[cur], 1.0)  # never below rounding
        if not split.any():
            break
        cur, s0, s1, h0, h1, gap, hm = (x[split] for x in (cur, s0, s1, h0, h1, gap, hm))
        # pieces short enough to pass the test if h is no lower inside than at their ends
        want = fine * np.maximum(hm, floor) / (1.0 + 0.5 * g * fine)
        k = np.clip(np.ceil(gap / want), 2, max_split).astype(np.int64)
        # the k - 1 new samples of each interval split
        rep = np.repeat(np.arange(len(k)), k - 1)
        j = np.arange(len(rep)) - np.repeat(np.cumsum(k - 1) - (k - 1), k - 1) + 1
        s_new = s0[rep] + (s1[rep] - s0[rep]) * j / k[rep]
        c_new = cur[rep]
        h_new = size(A[c_new] * (1 - s_new[:, None]) + B[c_new] * s_new[:, None])
        S.append(s_new), H.append(h_new), K.append(c_new)
        # its k pieces: from the interval's start or a new sample to the next new sample or its end
        first = np.cumsum(k - 1) - (k - 1)  # each interval's first new sample in s_new
        piece = np.repeat(np.arange(len(k)), k)
        q = np.arange(len(piece)) - np.repeat(np.cumsum(k) - k, k)  # 0 .. k-1
        lo_new, hi_new = first[piece] + q - 1, first[piece] + q
        is_first, is_last = q == 0, q == k[piece] - 1
        cur = cur[piece]
        s0 = np.where(is_first, s0[piece], s_new[np.maximum(lo_new, 0)])
        h0 = np.where(is_first, h0[piece], h_new[np.maximum(lo_new, 0)])
        s1 = np.where(is_last, s1[piece], s_new[np.minimum(hi_new, len(s_new) - 1)])
        h1 = np.where(is_last, h1[piece], h_new[np.minimum(hi_new, len(s_new) - 1)])
    s, h, cid = np.concatenate(S), np.concatenate(H), np.concatenate(K)
    order = np.lexsort((s, cid))
    s, h, cid = s[order], h[order], cid[order]
    off = np.concatenate([[0], np.cumsum(np.bincount(cid, minlength=C))])
    return s, h, off, cid
