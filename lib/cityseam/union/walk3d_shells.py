"""The prism walk's (:mod:`.walk3d`) shells: the boundary faces grouped into closed shells by
walking from face to face across edges (where more than two faces meet at an edge, the pairs are
taken through the solid by the smallest dihedral angle, so parts touching along an edge stay
separate shells), each shell with its own vertices; their measures (closed, signed volume m^3,
area m^2); and the per-shell repair of shells that touch themselves along an edge (a vertex per
face pair there).

Faces come as flat arrays (corners (n,3) int64 grid x, y and level rank, loops laid end to end);
the shells are laid out shell-major in :class:`Shells`.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .walk2d import WalkError, components, expand, perm_cycles, unique_rows
from .walk3d_loops import gather, member, next_index


def _cross_rows(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    """Row-wise cross products A x B of (n,3) arrays: np.cross's arithmetic, without its
    per-call checks (which cost more than the maths on the walk's arrays)."""
    cr = np.empty_like(A)
    cr[:, 0] = A[:, 1] * B[:, 2] - A[:, 2] * B[:, 1]
    cr[:, 1] = A[:, 2] * B[:, 0] - A[:, 0] * B[:, 2]
    cr[:, 2] = A[:, 0] * B[:, 1] - A[:, 1] * B[:, 0]
    return cr


def split_multi_edges(verts: np.ndarray, sfaces):
    """Give each face pair of an edge used by more than two faces of one shell its own copy.

    Where a shell touches itself along an edge whose ends are ordinary (manifold) vertices, the
    two face pairs would share one edge; a midpoint vertex per pair (same position, own index)
    makes the shell a 2-manifold by index. Pairs are the faces running the edge in opposite
    directions, matched in face order.
    """
    flat = np.concatenate([lp for f in sfaces for lp in f])
    lens = np.array([len(lp) for f in sfaces for lp in f])
    nb = flat[next_index(lens)]
    ek = np.minimum(flat, nb) * len(verts) + np.maximum(flat, nb)
    ek.sort()
    if len(ek) < 3 or not np.any(ek[2:] == ek[:-2]):
        return verts, sfaces
    uses: dict = {}
    for fi, face in enumerate(sfaces):
        for li, lp in enumerate(face):
            for k in range(len(lp)):
                a, b = int(lp[k]), int(lp[(k + 1) % len(lp)])
                uses.setdefault((min(a, b), max(a, b)), []).append((fi, li, a, b))
    multi = {e: u for e, u in uses.items() if len(u) > 2}
    if not multi:
        return verts, sfaces
    extra = []
    inserts: dict = {}  # (fi, li) -> {(a, b): new index}
    n = len(verts)
    for (i, j), us in sorted(multi.items()):
        fwd = [u for u in us if u[2] == i]
        bwd = [u for u in us if u[2] == j]
        for uf, ub in zip(fwd, bwd):
            m = n + len(extra)
            extra.append((verts[i] + verts[j]) / 2.0)
            for fi, li, a, b in (uf, ub):
                inserts.setdefault((fi, li), {})[(a, b)] = m
    out = []
    for fi, face in enumerate(sfaces):
        nf = []
        for li, lp in enumerate(face):
            ins = inserts.get((fi, li))
            if not ins:
                nf.append(lp)
                continue
            seq = []
            for k in range(len(lp)):
                a, b = int(lp[k]), int(lp[(k + 1) % len(lp)])
                seq.append(a)
                if (a, b) in ins:
                    seq.append(ins[(a, b)])
            nf.append(np.asarray(seq, np.int64))
        out.append(nf)
    return np.vstack([verts, np.asarray(extra)]), out


def shells_measures(shells) -> tuple[bool, np.ndarray, np.ndarray]:
    """(all closed, signed volumes (k,), areas (k,)) of polygon shells [(vertices, faces)], at once."""
    if not shells:
        return True, np.zeros(0), np.zeros(0)
    loops, face_sh, loop_face = [], [], []
    off = 0
    nfaces = 0
    for sh, (verts, faces) in enumerate(shells):
        for f in faces:
            for lp in f:
                loops.append(np.asarray(lp, np.int64) + off)
                loop_face.append(nfaces)
            face_sh.append(sh)
            nfaces += 1
        off += len(verts)
    V = np.concatenate([v for v, _ in shells])
    lens = np.array([len(lp) for lp in loops])
    a = np.concatenate(loops)
    b = a[next_index(lens)]
    starts = np.cumsum(lens) - lens
    lid = np.repeat(np.arange(len(loops)), lens)
    n = len(V)
    k = a * n + b
    uk, cnt = np.unique(k, return_counts=True)
    closed = bool(np.all(cnt == 1)) and bool(np.all(np.isin(b * n + a, uk)))
    cr = _cross_rows(V[a], V[b])
    p0 = V[a[starts]][lid]
    loop_face = np.asarray(loop_face, np.int64)
    face_sh = np.asarray(face_sh, np.int64)
    vols = np.zeros(len(shells))
    np.add.at(vols, face_sh[loop_face[lid]], np.einsum("ij,ij->i", p0, cr) / 6.0)
    nf = np.zeros((nfaces, 3))
    np.add.at(nf, loop_face[lid], cr)
    areas = np.zeros(len(shells))
    np.add.at(areas, face_sh, 0.5 * np.linalg.norm(nf, axis=1))
    return closed, vols, areas


def _shell_measures(vertices: np.ndarray, faces) -> tuple[bool, float, float]:
    """(closed, signed volume m^3, area m^2) of a polygon shell.

    closed: every directed loop edge occurs once and its reverse once (by vertex index).
    Volume by the divergence theorem over the loops, area by Newell normals per face.
    """
    loops = [np.asarray(lp, np.int64) for f in faces for lp in f]
    face_of = np.repeat(np.arange(len(faces)), [len(f) for f in faces])
    lens = np.array([len(lp) for lp in loops])
    a = np.concatenate(loops)
    starts = np.cumsum(lens) - lens
    lid = np.repeat(np.arange(len(loops)), lens)
    b = a[next_index(lens)]
    n = len(vertices)
    k = a * n + b
    rk = b * n + a
    uk, cnt = np.unique(k, return_counts=True)
    closed = bool(np.all(cnt == 1)) and len(uk) == len(k) and bool(np.all(np.isin(rk, uk)))
    P, Q = vertices[a], vertices[b]
    cr = np.cross(P, Q)
    p0 = vertices[a[starts]][lid]
    vol = float(np.einsum("ij,ij->", p0, cr)) / 6.0
    nf = np.zeros((len(faces), 3))
    np.add.at(nf, face_of[lid], cr)
    area = 0.5 * float(np.linalg.norm(nf, axis=1).sum())
    return closed, vol, area


def _faces_area(vertices: np.ndarray, faces) -> float:
    total = 0.0
    for face in faces:
        n = np.zeros(3)
        for lp in face:
            p = vertices[lp]
            n += np.cross(p, np.roll(p, -1, axis=0)).sum(axis=0)
        total += 0.5 * float(np.linalg.norm(n))
    return total


def _icross(a, b):
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def _idot(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def _pair_around_edge(uses, d, normals_of):
    """Pair the face uses of one edge: each with its neighbour across the solid (smallest dihedral).

    uses: list of (use id, direction sign +1 along d / -1, face id). Returns list of (use, use).
    """
    import functools

    ws = []
    for _u, sgn, f in uses:
        n = normals_of[f]
        t = (sgn * d[0], sgn * d[1], sgn * d[2])
        ws.append(_icross(n, t))  # into the face, perpendicular to the edge
    r = ws[0]

    def half(w):
        s = _idot(_icross(r, w), d)
        return 0 if (s > 0 or (s == 0 and _idot(r, w) > 0)) else 1

    def cmp(i, j):
        hi_, hj = half(ws[i]), half(ws[j])
        if hi_ != hj:
            return -1 if hi_ < hj else 1
        s = _idot(_icross(ws[i], ws[j]), d)
        return -1 if s > 0 else (1 if s < 0 else 0)

    order = sorted(range(len(uses)), key=functools.cmp_to_key(cmp))
    inside = [_idot(_icross(d, ws[i]), normals_of[uses[i][2]]) < 0 for i in order]
    if inside.count(True) * 2 != len(order):
        raise WalkError("faces around a non-manifold edge do not alternate (internal error)")
    s0 = inside.index(True)
    pairs = []
    k = len(order)
    for j in range(0, k, 2):
        a_, b_ = order[(s0 + j) % k], order[(s0 + j + 1) % k]
        if not inside[(s0 + j) % k] or uses[a_][1] == uses[b_][1]:
            raise WalkError("faces around a non-manifold edge do not alternate (internal error)")
        pairs.append((uses[a_][0], uses[b_][0]))
    return pairs


@dataclass
class Shells:
    """Faces split into shells, each shell with its own vertices (see :func:`split_shells`).

    Faces, loops and corners in shell-major order (within a shell: the input order).
    V (nv,3) int64: the shells' vertices one after the other, shell s owning V[v_start[s]:v_start[s+1]].
    face_order (nf,): input face ids; face_start (n_shells+1,) into it; face_loop_start (nf+1,):
    each face's loops. loop_len, loop_start (into loc), loop_face (input face id), loop_shell.
    loc (n,): each corner's vertex index within its shell; loc_global = loc + its shell's v_start.
    shell_of (nf,): per input face. places: non-manifold places (grid).
    """

    V: np.ndarray
    v_start: np.ndarray
    face_order: np.ndarray
    face_start: np.ndarray
    face_loop_start: np.ndarray
    loop_len: np.ndarray
    loop_start: np.ndarray
    loop_face: np.ndarray
    loop_shell: np.ndarray
    loc: np.ndarray
    loc_global: np.ndarray
    shell_of: np.ndarray
    places: list

    @property
    def n_shells(self) -> int:
        return len(self.v_start) - 1

    def shell_faces(self, s: int) -> list:
        """Faces of shell s as lists of local index loops."""
        out = []
        ls, fls = self.loop_start, self.face_loop_start
        for f in range(int(self.face_start[s]), int(self.face_start[s + 1])):
            out.append([self.loc[ls[k]:ls[k + 1]] for k in range(int(fls[f]), int(fls[f + 1]))])
        return out


def split_shells(fv: np.ndarray, loop_len: np.ndarray, loop_face: np.ndarray, nf: int, normals: np.ndarray,
            vv=None) -> Shells:
    """Split the faces into shells and give every shell its own vertices.

    fv (n,3) int64: corners of the loops laid end to end, loop_len (L,), loop_face (L,)
    non-decreasing, normals (nf,3) int64; vv: unique_rows(fv) when known.
    """
    loop_len = np.asarray(loop_len, np.int64)
    V, vid = vv if vv is not None else unique_rows(fv)
    nco = len(vid)
    lstart = np.cumsum(loop_len) - loop_len
    loop_of = np.repeat(np.arange(len(loop_len)), loop_len)
    local = np.arange(nco) - lstart[loop_of]
    nxt_corner = lstart[loop_of] + (local + 1) % loop_len[loop_of]
    face_of = np.asarray(loop_face, np.int64)[loop_of]
    a, b = vid, vid[nxt_corner]  # use u = corner u -> next corner
    lo, hi = np.minimum(a, b), np.maximum(a, b)
    ekey = lo * len(V) + hi
    order = np.argsort(ekey, kind="stable")
    ek = ekey[order]
    brk = np.flatnonzero(np.diff(ek)) + 1
    starts = np.concatenate([[0], brk])
    ends = np.concatenate([brk, [len(ek)]])
    cnt = ends - starts
    partner = np.full(nco, -1, np.int64)
    two = cnt == 2
    u1, u2 = order[starts[two]], order[starts[two] + 1]
    if np.any(a[u1] == a[u2]):
        raise WalkError("two faces run along an edge the same way (internal error)")
    partner[u1], partner[u2] = u2, u1
    places = []
    for s, e_ in zip(starts[~two].tolist(), ends[~two].tolist()):
        us = order[s:e_].tolist()
        if len(us) % 2:
            raise WalkError("an edge of the boundary is used by an odd number of faces (internal error)")
        ua, ub = int(lo[us[0]]), int(hi[us[0]])
        d = tuple(int(x) for x in (V[ub] - V[ua]))
        uses = [(u, 1 if a[u] == ua else -1, int(face_of[u])) for u in us]
        normals_of = {f: tuple(int(x) for x in normals[f]) for _, _, f in uses}
        for p, q in _pair_around_edge(uses, d, normals_of):
            partner[p], partner[q] = q, p
        places.append(("edge", V[ua].tolist(), V[ub].tolist()))
    _, shell_of = components(nf, face_of, face_of[partner])
    # corners: the start of use u is the end of its partner
    # (corner k and the corner after its partner's are one point: the corners around a vertex are
    # the cycles of that permutation)
    sigma = nxt_corner[partner]
    if np.all(partner >= 0) and np.all(np.bincount(sigma, minlength=nco) == 1):
        n_cc, corner_comp = perm_cycles(sigma)
    else:
        rows = np.concatenate([np.arange(nco), nxt_corner])
        cols = np.concatenate([nxt_corner[partner], partner])
        n_cc, corner_comp = components(nco, rows, cols)
    # non-manifold vertices: one point, several corner groups in one shell or across shells
    comp_vertex = np.empty(n_cc, np.int64)
    comp_vertex[corner_comp] = vid  # the corners of a group are one point
    multi = np.flatnonzero(np.bincount(comp_vertex, minlength=len(V)) > 1)
    if len(multi):
        on_edge = set()
        for pl in places:
            on_edge.add(tuple(pl[1]))
            on_edge.add(tuple(pl[2]))
        for v in multi.tolist():
            if tuple(V[v].tolist()) not in on_edge:
                places.append(("vertex", V[v].tolist()))
    n_sh = int(shell_of.max()) + 1
    # shell-major order of faces, loops and corners
    face_order = np.argsort(shell_of, kind="stable")
    face_start = np.searchsorted(shell_of[face_order], np.arange(n_sh + 1))
    fl0 = np.searchsorted(loop_face, np.arange(nf), side="left")
    fl1 = np.searchsorted(loop_face, np.arange(nf), side="right")
    _, loop_order = expand(fl0[face_order], fl1[face_order])
    face_loop_start = np.concatenate([[0], np.cumsum((fl1 - fl0)[face_order])])
    ll = loop_len[loop_order]
    _, corder = expand(lstart[loop_order], lstart[loop_order] + ll)
    # each shell's vertices: corner groups numbered by first use in the shell's corner order
    comp_o = corner_comp[corder]
    firstpos = np.full(n_cc, nco, np.int64)
    np.minimum.at(firstpos, comp_o, np.arange(nco))
    at = np.full(nco, -1, np.int64)
    at[firstpos] = np.arange(n_cc)
    by_first = at[at >= 0]  # groups by first use
    newidx = np.empty(n_cc, np.int64)
    newidx[by_first] = np.arange(n_cc)
    first_corner = corder[firstpos[by_first]]
    Vs = V[vid[first_corner]]
    v_start = np.searchsorted(shell_of[face_of[first_corner]], np.arange(n_sh + 1))
    loc_global = newidx[comp_o]
    corner_shell = shell_of[face_of[corder]]
    loc = loc_global - v_start[corner_shell]
    loop_start = np.concatenate([[0], np.cumsum(ll)])
    lf = np.asarray(loop_face, np.int64)[loop_order]
    return Shells(Vs, v_start, face_order, face_start, face_loop_start, ll, loop_start, lf, shell_of[lf],
                   loc, loc_global, shell_of, places)


def self_touching_shells(sh: Shells) -> np.ndarray:
    """Shells with an edge used by more than two of their faces (ascending)."""
    a = sh.loc_global
    if len(a) == 0:
        return np.zeros(0, np.int64)
    b = a[next_index(sh.loop_len)]
    n = len(sh.V)
    ek = np.minimum(a, b) * n + np.maximum(a, b)
    o = np.argsort(ek, kind="stable")
    eks = ek[o]
    if len(eks) < 3:
        return np.zeros(0, np.int64)
    hit = np.flatnonzero(eks[2:] == eks[:-2])
    if len(hit) == 0:
        return np.zeros(0, np.int64)
    corner_loop = np.repeat(np.arange(len(sh.loop_len)), sh.loop_len)
    return np.unique(sh.loop_shell[corner_loop[o[hit]]])


def measures_flat(Vm: np.ndarray, sh: Shells, skip: np.ndarray):
    """(closed, signed volumes (n_shells,), areas (n_shells,)) as shells_measures computes them,
    for every shell but those in ``skip`` (their entries are left 0)."""
    n_sh = sh.n_shells
    vols = np.zeros(n_sh)
    areas = np.zeros(n_sh)
    skipm = np.zeros(n_sh, bool)
    skipm[skip] = True
    lsel = np.flatnonzero(~skipm[sh.loop_shell])
    if len(lsel) == 0:
        return True, vols, areas
    if len(skip):
        idx, lens = gather(sh.loop_len, lsel, np.zeros(len(lsel), bool))
        a = sh.loc_global[idx]
        lf = sh.loop_face[lsel]
    else:
        a, lens, lf = sh.loc_global, sh.loop_len, sh.loop_face
    # faces numbered in order of appearance (loops of a face are contiguous)
    newf = np.concatenate([[True], lf[1:] != lf[:-1]])
    loop_face = np.cumsum(newf) - 1
    face_sh = sh.shell_of[lf[newf]]
    nfaces = int(newf.sum())
    V = Vm
    b = a[next_index(lens)]
    starts = np.cumsum(lens) - lens
    lid = np.repeat(np.arange(len(lens)), lens)
    n = len(V)
    ks = np.sort(a * n + b)
    closed = not bool(np.any(ks[1:] == ks[:-1])) and bool(np.all(member(b * n + a, ks)))
    cr = _cross_rows(V[a], V[b])
    p0 = V[a[starts]][lid]
    # bincount adds in index order, as np.add.at does: the same floating-point sums, faster
    vols += np.bincount(face_sh[loop_face[lid]], np.einsum("ij,ij->i", p0, cr) / 6.0, minlength=n_sh)
    nfv = np.empty((nfaces, 3))
    fl = loop_face[lid]
    for c in range(3):
        nfv[:, c] = np.bincount(fl, cr[:, c], minlength=nfaces)
    areas += np.bincount(face_sh, 0.5 * np.linalg.norm(nfv, axis=1), minlength=n_sh)
    return closed, vols, areas
