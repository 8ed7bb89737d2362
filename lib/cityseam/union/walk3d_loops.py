"""The prism walk's (:mod:`.walk3d`) steps on loops laid end to end: the z-interval sets of the
arrangement's faces, the roof and floor polygons, the wall intervals and their merging per plane,
and the conformity passes (T-junctions on vertical edges closed, straight-on vertices removed).

Every function takes all faces at once as flat arrays: corners (n,2) or (n,3) int64 (grid x, y and,
for 3D corners, the rank of the level), loop lengths (L,) with the loops one after the other, and
per-loop owners; Python loops run only over the rare cases (pinched loops, holes). Split from
walk3d.py so that the walk's outline stays readable there.
"""
from __future__ import annotations

import numpy as np

from .walk2d import (
    Segments,
    WalkError,
    boundary_loops_flat,
    build_arrangement,
    contains_doubled,
    expand,
    loop_area2,
    split_pinched,
    unique_rows,
)


def next_index(lens: np.ndarray) -> np.ndarray:
    """For loops of the given lengths laid end to end: the index of each corner's successor."""
    total = int(lens.sum())
    nxt = np.arange(1, total + 1)
    ends = np.cumsum(lens)
    nxt[ends - 1] = ends - lens
    return nxt


def member(q: np.ndarray, keys: np.ndarray) -> np.ndarray:
    """(n,) bool: q[i] occurs in the sorted int64 array keys."""
    if len(keys) == 0:
        return np.zeros(len(q), bool)
    i = np.searchsorted(keys, q)
    return keys[np.minimum(i, len(keys) - 1)] == q


def merge_intervals_flat(c: np.ndarray, a: np.ndarray, b: np.ndarray, nz: int):
    """Per group c, the union of closed intervals [a, b] (ranks < nz): touching ones merged.

    Returns (group, a, b) of the merged intervals sorted by (group, a)."""
    if len(c) == 0:
        z = np.zeros(0, np.int64)
        return z, z.copy(), z.copy()
    A = c * nz + a
    B = c * nz + b
    o = np.lexsort((B, A))
    A, B = A[o], B[o]
    M = np.maximum.accumulate(B)
    new = np.ones(len(A), bool)
    new[1:] = A[1:] > M[:-1]
    s = np.flatnonzero(new)
    e = np.concatenate([s[1:] - 1, [len(A) - 1]])
    ra, rb = A[s], M[e]
    cc = ra // nz
    return cc, ra - cc * nz, rb - cc * nz


def cycle_area2(pts, origin, target, cyc, nc):
    """(nc,) twice the signed area of every cycle, exact (int64, or object for huge extents)."""
    q = pts - pts.min(axis=0)
    if len(q) and int(q.max()) < (1 << 31):
        cr = q[origin, 0] * q[target, 1] - q[target, 0] * q[origin, 1]
        a2 = np.zeros(nc, np.int64)
        np.add.at(a2, cyc, cr)  # int64 wraps; the per-cycle sums fit, so they are exact
        return a2
    cr = (pts[origin, 0].astype(object) * pts[target, 1].astype(object)
          - pts[target, 0].astype(object) * pts[origin, 1].astype(object))
    a2 = np.array([0] * nc, dtype=object)
    for c, v in zip(cyc.tolist(), cr.tolist()):
        a2[c] += v
    return a2


def gather(lens: np.ndarray, sel: np.ndarray, rev: np.ndarray):
    """Corner indices of loops ``sel`` (loops laid end to end with lengths ``lens``), each loop
    reversed where ``rev``; returns (indices, lengths of the selected loops)."""
    starts = np.cumsum(lens) - lens
    L = lens[sel]
    own = np.repeat(np.arange(len(sel)), L)
    j = np.arange(int(L.sum())) - np.repeat(np.cumsum(L) - L, L)
    j = np.where(rev[own], L[own] - 1 - j, j)
    return starts[sel][own] + j, L


def split_pinched_flat(P: np.ndarray, lens: np.ndarray, vidx: np.ndarray, nv: int):
    """split_pinched over loops laid end to end: (corners, lengths, source loop per loop).

    vidx: (n,) vertex index of each corner (equal points, equal index)."""
    L = len(lens)
    lid = np.repeat(np.arange(L), lens)
    key = np.sort(lid * nv + vidx)
    dup = key[1:][key[1:] == key[:-1]]
    bad = np.unique(dup // nv)
    if len(bad) == 0:
        return P, lens, np.arange(L)
    starts = np.concatenate([[0], np.cumsum(lens)])
    cp, cl, cs = [], [], []
    prev = 0
    for f in bad.tolist():
        if f > prev:
            cp.append(P[starts[prev]:starts[f]])
            cl.append(lens[prev:f])
            cs.append(np.arange(prev, f))
        pieces = split_pinched(P[starts[f]:starts[f + 1]])
        for q in pieces:
            cp.append(q)
        cl.append(np.array([len(q) for q in pieces], np.int64))
        cs.append(np.full(len(pieces), f, np.int64))
        prev = f + 1
    if prev < L:
        cp.append(P[starts[prev]:])
        cl.append(lens[prev:])
        cs.append(np.arange(prev, L))
    return (np.concatenate(cp).reshape(-1, 2), np.concatenate(cl).astype(np.int64),
            np.concatenate(cs).astype(np.int64))


def _loops_area2(P: np.ndarray, lens: np.ndarray) -> np.ndarray:
    """Twice the signed area of every loop (loops laid end to end, each of length >= 1), exact."""
    L = len(lens)
    if L == 0:
        return np.zeros(0, np.int64)
    starts = np.cumsum(lens) - lens
    lid = np.repeat(np.arange(L), lens)
    mn = np.minimum.reduceat(P, starts, axis=0)
    q = P - mn[lid]
    ext = np.maximum.reduceat(q, starts, axis=0).max(axis=1)
    nxt = next_index(lens)
    cr = q[:, 0] * q[nxt, 1] - q[nxt, 0] * q[:, 1]
    a2 = np.add.reduceat(cr, starts)
    big = np.flatnonzero(ext >= (1 << 31))
    if len(big):
        a2 = a2.astype(object)
        for i in big.tolist():
            a2[i] = loop_area2(P[starts[i]:starts[i] + lens[i]])
    return a2


def assemble_flat(P: np.ndarray, lens: np.ndarray, gkey: np.ndarray):
    """assemble_indices for loops laid end to end, per group, all groups at once.

    P (n,2) int64 corners of simple loops (region on the left), lens (L,), gkey (L,): group key;
    groups are taken in ascending key, loops of a group in their order. Returns (outer (m,) loop
    index per polygon, loops (k,) of the polygons in order, outer first then holes, count (m,)).
    """
    a2 = _loops_area2(P, lens)
    order = np.argsort(gkey, kind="stable")
    pos_a = a2[order] > 0
    neg_a = a2[order] < 0
    outers = order[pos_a]
    holes = order[neg_a]
    if len(holes) == 0:
        return outers, outers, np.ones(len(outers), np.int64)
    starts = np.cumsum(lens) - lens
    olo = np.minimum.reduceat(P, starts, axis=0)[outers] if len(outers) else np.zeros((0, 2), np.int64)
    ohi = np.maximum.reduceat(P, starts, axis=0)[outers] if len(outers) else np.zeros((0, 2), np.int64)
    og = gkey[outers]
    oa = a2[outers]
    best_of = np.empty(len(holes), np.int64)
    for i, hk in enumerate(holes.tolist()):
        s = int(starts[hk])
        px2, py2 = int(P[s, 0] + P[s + 1, 0]), int(P[s, 1] + P[s + 1, 1])  # an edge midpoint, doubled
        r0 = int(np.searchsorted(og, gkey[hk], side="left"))
        r1 = int(np.searchsorted(og, gkey[hk], side="right"))
        lo_, hi_ = olo[r0:r1], ohi[r0:r1]
        cand = r0 + np.flatnonzero((2 * lo_[:, 0] <= px2) & (px2 <= 2 * hi_[:, 0])
                                   & (2 * lo_[:, 1] <= py2) & (py2 <= 2 * hi_[:, 1]))
        best, best_area = -1, None
        for j in cand.tolist():
            k = int(outers[j])
            if (best_area is None or oa[j] < best_area) and contains_doubled(
                    P[starts[k]:starts[k] + lens[k]], px2, py2) != 0:
                best, best_area = j, oa[j]
        if best < 0:
            raise WalkError("a hole loop lies in no outer loop")
        best_of[i] = best
    # interleave: each outer, then its holes in their order
    key_pos = np.concatenate([np.arange(len(outers)), best_of])
    key_kind = np.concatenate([np.zeros(len(outers), np.int64), np.ones(len(holes), np.int64)])
    key_seq = np.concatenate([np.zeros(len(outers), np.int64), np.arange(len(holes))])
    o = np.lexsort((key_seq, key_kind, key_pos))
    loops = np.concatenate([outers, holes])[o]
    count = 1 + np.bincount(best_of, minlength=len(outers))
    return outers, loops, count


def wall_intervals(cyc, iv_start, iv_a, iv_b, ne):
    """Per half-edge h, the maximal z-intervals where the face on its left is solid and the face
    on its right is not. Returns (half-edge, z0, z1) sorted by (h, z0)."""
    z = np.zeros(0, np.int64)
    h_all = np.arange(2 * ne)
    ca, cb = cyc, cyc[h_all ^ 1]
    ha, pa = expand(iv_start[ca], iv_start[ca + 1])
    hb, pb = expand(iv_start[cb], iv_start[cb + 1])
    if len(ha) == 0:
        return z, z, z
    nz = int(max(iv_b.max(), 0)) + 2
    ev_h = np.concatenate([ha, ha, hb, hb])
    ev_z = np.concatenate([iv_a[pa], iv_b[pa], iv_a[pb], iv_b[pb]])
    na, nb = len(ha), len(hb)
    dA = np.concatenate([np.ones(na, np.int64), -np.ones(na, np.int64), np.zeros(2 * nb, np.int64)])
    dB = np.concatenate([np.zeros(2 * na, np.int64), np.ones(nb, np.int64), -np.ones(nb, np.int64)])
    key = ev_h * nz + ev_z
    o = np.argsort(key, kind="stable")
    key = key[o]
    brk = np.flatnonzero(np.diff(key)) + 1
    st = np.concatenate([[0], brk])
    uk = key[st]
    SA = np.cumsum(np.add.reduceat(dA[o], st))
    SB = np.cumsum(np.add.reduceat(dB[o], st))
    wall = (SA > 0) & (SB == 0)
    wall[-1] = False
    prev = np.concatenate([[False], wall[:-1]])
    nxt = np.concatenate([wall[1:], [False]])
    s = np.flatnonzero(wall & ~prev)
    e = np.flatnonzero(wall & ~nxt) + 1
    hh = uk[s] // nz
    return hh, uk[s] - hh * nz, uk[e] - hh * nz


def merge_walls(arr, wall_h, z0, z1):
    """Merge the wall rectangles of each plane (line and facing) by a 2D walk in (p, z).

    wall_h: (k,) half-edges, z0, z1: (k,) level ranks. A plane with a single rectangle is that
    rectangle; the others are merged all at once, each plane in its own tile of one (p, z) plane.
    Returns (corners (n,3) int64, loop lengths, loop -> face, normals (f,3) int64): faces' loops
    CCW seen from outside, outer loop first.
    """
    z = np.zeros(0, np.int64)
    if len(wall_h) == 0:
        return np.zeros((0, 3), np.int64), z, z, np.zeros((0, 3), np.int64)
    origin, target = arr.origin(), arr.target()
    P = arr.points
    o, t = origin[wall_h], target[wall_h]
    d = P[t] - P[o]
    g = np.gcd(np.abs(d[:, 0]), np.abs(d[:, 1]))
    dr = d // g[:, None]
    c = dr[:, 0] * P[o, 1] - dr[:, 1] * P[o, 0]
    keys, gi = unique_rows(np.column_stack([dr, c]))
    G = len(keys)
    count = np.bincount(gi, minlength=G)
    # planes with one rectangle: (o, z0), (t, z0), (t, z1), (o, z1) faces right of o -> t: outward
    single = np.flatnonzero(count[gi] == 1)
    A, B = P[o[single]], P[t[single]]
    za, zb = z0[single], z1[single]
    ks = len(single)
    fv_s = np.empty((ks, 4, 3), np.int64)
    fv_s[:, 0, :2], fv_s[:, 0, 2] = A, za
    fv_s[:, 1, :2], fv_s[:, 1, 2] = B, za
    fv_s[:, 2, :2], fv_s[:, 2, 2] = B, zb
    fv_s[:, 3, :2], fv_s[:, 3, 2] = A, zb
    n_s = np.column_stack([dr[single, 1], -dr[single, 0], np.zeros(ks, np.int64)])
    multi = np.flatnonzero(count[gi] > 1)
    if len(multi) == 0:
        return fv_s.reshape(-1, 3), np.full(ks, 4, np.int64), np.arange(ks), n_s
    groups, gl = np.unique(gi[multi], return_inverse=True)
    gl = gl.reshape(-1)
    keys_m = keys[groups]
    o, t, z0, z1 = o[multi], t[multi], z0[multi], z1[multi]
    Gm = len(groups)
    axis_g = np.where(np.abs(keys_m[:, 0]) >= np.abs(keys_m[:, 1]), 0, 1)
    ax = axis_g[gl]
    po, pt = P[o, ax], P[t, ax]
    plo, phi = np.minimum(po, pt), np.maximum(po, pt)
    pmin = np.full(Gm, np.iinfo(np.int64).max)
    np.minimum.at(pmin, gl, plo)
    pmax = np.full(Gm, np.iinfo(np.int64).min)
    np.maximum.at(pmax, gl, phi)
    # level ranks are scaled so that rectangles are not needle-thin for the grid index
    zs = int(max(1, np.median(phi - plo) // max(1, int(np.median(z1 - z0)))))
    W = int((pmax - pmin).max()) + 3
    H = (int(z1.max()) + 3) * zs
    ncols = int(np.ceil(np.sqrt(Gm)))
    col, row = np.arange(Gm) % ncols, np.arange(Gm) // ncols
    X0 = col[gl] * W + (plo - pmin[gl]) + 1
    X1 = col[gl] * W + (phi - pmin[gl]) + 1
    Z0 = row[gl] * H + z0 * zs + zs
    Z1 = row[gl] * H + z1 * zs + zs
    a = np.concatenate([np.column_stack([X0, Z0]), np.column_stack([X1, Z0]),
                        np.column_stack([X1, Z1]), np.column_stack([X0, Z1])])
    b = np.concatenate([np.column_stack([X1, Z0]), np.column_stack([X1, Z1]),
                        np.column_stack([X0, Z1]), np.column_stack([X0, Z0])])
    m = len(a)
    arr2 = build_arrangement(Segments(a, b, np.zeros(m, np.int64), np.ones(m, np.int64)))
    inside = arr2.covered()
    h2 = np.arange(2 * arr2.n_pieces)
    hs = np.flatnonzero(inside[arr2.cycle] & ~inside[arr2.cycle[h2 ^ 1]])
    _, lst, lhs = boundary_loops_flat(arr2, hs, np.zeros(len(hs), np.int64))
    o2 = arr2.origin()
    Q, qlen, _ = split_pinched_flat(arr2.points[o2[lhs]], np.diff(lst), o2[lhs], len(arr2.points))
    outer, f_loops, f_n = assemble_flat(Q, qlen, np.zeros(len(qlen), np.int64))
    # (group, p) -> (x, y) from the wall ends
    key_xy = np.concatenate([gl * W + (po - pmin[gl]), gl * W + (pt - pmin[gl])])
    xy = np.concatenate([P[o], P[t]])
    uk, ui = np.unique(key_xy, return_index=True)
    uxy = xy[ui]
    qstart = np.cumsum(qlen) - qlen
    first = Q[qstart[outer]]
    cg = (first[:, 0] - 1) // W
    rg = (first[:, 1] - zs) // H
    grp = rg * ncols + cg
    keep = ((axis_g[grp] == 0) & (keys_m[grp, 0] > 0)) | ((axis_g[grp] == 1) & (keys_m[grp, 1] > 0))
    nfm = len(outer)
    loop_face_m = np.repeat(np.arange(nfm), f_n)
    idx, llen = gather(qlen, f_loops, ~keep[loop_face_m])
    cf = np.repeat(loop_face_m, llen)
    lp = Q[idx]
    p = lp[:, 0] - 1 - cg[cf] * W  # p - pmin
    zq = lp[:, 1] - zs - rg[cf] * H
    if np.any(zq % zs):
        raise WalkError("a merged wall corner is off its levels (internal error)")
    kq = grp[cf] * W + p
    q = np.searchsorted(uk, kq)
    if np.any(q >= len(uk)) or np.any(uk[np.minimum(q, len(uk) - 1)] != kq):
        raise WalkError("a merged wall corner has no ground point (internal error)")
    fv_m = np.column_stack([uxy[q], zq // zs])
    n_m = np.column_stack([keys_m[grp, 1], -keys_m[grp, 0], np.zeros(nfm, np.int64)])
    return (np.concatenate([fv_s.reshape(-1, 3), fv_m]), np.concatenate([np.full(ks, 4, np.int64), llen]),
            np.concatenate([np.arange(ks), loop_face_m + ks]), np.concatenate([n_s, n_m]))


def insert_vertical(fv: np.ndarray, lens: np.ndarray):
    """Insert into every vertical edge the corners of other faces lying on it (closes T-junctions).

    fv: (n,3) int64 corners of loops laid end to end with lengths lens. Returns (fv, lens, vv) with
    vv = unique_rows(fv) of the result when it was cheap to keep (points packed into one key), else None.
    """
    nxt = next_index(lens)
    z, zn = fv[:, 2], fv[nxt, 2]
    lo, hi = np.minimum(z, zn), np.maximum(z, zn)
    lo3 = fv.min(axis=0)
    span = fv.max(axis=0) - lo3 + 1
    if float(np.prod(span.astype(float))) < 2.0 ** 62:
        # one key per point, lexicographic (x, y, z): the unique keys are unique_rows(fv)
        s1, s2 = int(span[1]), int(span[2])
        q = fv - lo3
        key = (q[:, 0] * s1 + q[:, 1]) * s2 + q[:, 2]
        keys, vid = np.unique(key, return_inverse=True)
        vid = vid.reshape(-1)
        xyk = key - q[:, 2]
        zoff = int(lo3[2])
    else:
        _, xyi = unique_rows(fv[:, :2])
        ZB = int(fv[:, 2].max()) + 2
        keys, vid = np.unique(xyi * ZB + fv[:, 2]), None
        xyk = xyi * ZB
        zoff = 0
    vi = np.flatnonzero((xyk == xyk[nxt]) & (z != zn))  # vertical edges
    k0 = np.zeros(len(fv), np.int64)
    k1 = np.zeros(len(fv), np.int64)
    k0[vi] = np.searchsorted(keys, xyk[vi] + (lo[vi] - zoff), side="right")
    k1[vi] = np.searchsorted(keys, xyk[vi] + (hi[vi] - zoff), side="left")
    cnt = k1 - k0

    def table(vid_):
        if vid_ is None:
            return None
        V = np.empty((len(keys), 3), np.int64)
        V[:, 2] = keys % s2
        rest = keys // s2
        V[:, 1] = rest % s1
        V[:, 0] = rest // s1
        return V + lo3, vid_

    if not cnt.any():
        return fv, lens, table(vid)
    tot = 1 + cnt
    own = np.repeat(np.arange(len(fv)), tot)
    j = np.arange(int(tot.sum())) - np.repeat(np.cumsum(tot) - tot, tot)
    out = fv[own]
    ins = j > 0
    oi, ji = own[ins], j[ins] - 1
    kk = np.where(z[oi] > zn[oi], k1[oi] - 1 - ji, k0[oi] + ji)
    out[ins, 2] = keys[kk] - xyk[oi] + zoff
    lid = np.repeat(np.arange(len(lens)), lens)
    new_lens = lens + np.bincount(lid, cnt, minlength=len(lens)).astype(np.int64)
    if vid is None:
        return out, new_lens, None
    vid_new = vid[own]
    vid_new[ins] = kk
    return out, new_lens, table(vid_new)


def drop_straight(fv: np.ndarray, lens: np.ndarray, vv=None):
    """Remove vertices with exactly two neighbours in line with them (the surface goes straight on).

    vv: unique_rows(fv) when known. Returns (fv, lens, (V, vid)): the corners left and unique_rows of them."""
    V, vid = vv if vv is not None else unique_rows(fv)
    nxt = vid[next_index(lens)]
    nV = len(V)
    ek = np.unique(np.minimum(vid, nxt) * nV + np.maximum(vid, nxt))
    e0, e1 = ek // nV, ek % nV
    deg = np.bincount(e0, minlength=nV) + np.bincount(e1, minlength=nV)
    cand = np.flatnonzero(deg == 2)
    removable = np.zeros(len(V), bool)
    if len(cand):
        # the two neighbours of a degree-2 vertex: the smaller and the larger one
        n1 = np.full(nV, nV, np.int64)
        np.minimum.at(n1, e0, e1)
        np.minimum.at(n1, e1, e0)
        n2 = np.full(nV, -1, np.int64)
        np.maximum.at(n2, e0, e1)
        np.maximum.at(n2, e1, e0)
        n1, n2 = n1[cand], n2[cand]
        u = V[cand] - V[n1]
        w = V[n2] - V[cand]
        cr = np.cross(u, w)
        straight = ~cr.any(axis=1) & (np.einsum("ij,ij->i", u, w) > 0)
        removable[cand[straight]] = True
    if not removable.any():
        return fv, lens, (V, vid)
    keep = ~removable[vid]
    lid = np.repeat(np.arange(len(lens)), lens)
    nl = np.bincount(lid, keep, minlength=len(lens)).astype(np.int64)
    if np.any(nl < 3):
        raise WalkError("a face collapsed while removing straight vertices (internal error)")
    # the vertices left keep their (lexicographic) order: unique_rows of the new corners
    rank = np.cumsum(~removable) - 1
    return fv[keep], nl, (V[~removable], rank[vid[keep]])
