"""The 3D boundary walk over general closed planar-faced polyhedra (paper section 3.1.2).

Input: closed, outward-oriented polyhedra with planar polygonal faces (holes allowed), in the
local frame (metres): sloped roofs, terrain-hugging solids, imported closed meshes. Output: the
closed, outward-oriented, 2-manifold shells of the external boundary of their union, coplanar
adjacent faces merged into one planar face (with holes where needed), enclosed voids left out.
Vertical prisms have a faster, exact walk of their own (:mod:`.walk3d`); this one takes any
planar facets.

How (the wavefront of propagation sites of the paper):

* Every input vertex is snapped to the grid (``tol.precision``). A face that is not planar within
  ``eps`` = precision / 1000 after snapping is split into triangles (noted).
* A facet's *arrangement* is built when the walk first needs it: the facet's boundary edges and
  the segments where it meets the facets of other polyhedra whose bounding boxes overlap it
  (coplanar facets give their boundary edges), all in the facet's plane. Faces of the
  arrangement are the cycles of a half-edge structure, with holes for islands.
* Intersection points are computed in float64 and shared: each segment (an input edge, or the
  intersection of an unordered pair of facets) is computed once and cut once at the points where
  third facets cross it; every point goes through one registry that merges points closer than
  ``eps``. Then every segment is cut at every point lying on it within eps (one pass over all
  segments: nearly coplanar facets and collinear overlaps can put a point on a segment that no
  computation cut). So a segment has the same vertices in every arrangement it appears in, and
  faces of different facets meet edge to edge, without T-junctions. Only the input vertices are
  on the grid; intersection points are not rounded to it (faces stay planar, volumes exact to
  ~1e-12), which is the rule that keeps them consistent here.
* The walk starts from a face of an extreme facet (largest vertex, normal furthest along +x)
  that is outside every other polyhedron. A site is (face, directed edge). At a site, all
  faces (of any facet) that contain the edge are candidates; the walk continues on the one met
  first when the current face's half-plane is turned about the edge through the empty side (the
  smallest dihedral angle through the outside), ties broken by the lowest facet (coplanar
  duplicates). Only faces running the edge the other way round can continue the surface (in
  exact arithmetic the first face met always does). Visited (facet, face) pairs are marked;
  ``max_steps`` bounds the sites.
  A polyhedron no walk reached is tested in the same way (an outside face starts a new walk; one
  inside the others adds nothing); enclosed voids are never reached from outside. Outside every
  other polyhedron is not outside the union, though: a start face may bound an enclosed void (a
  courtyard closed by other parts), and the walk from it goes round the void alone, a closed
  surface of negative volume. Such a walk is taken back (its faces stay visited, its polyhedra
  are not counted as reached) and the search for a start goes on; only walks enclosing a positive
  volume are kept.
* Post-processing: the faces around every edge are paired through the solid (smallest dihedral
  angle through the inside), so parts that meet only along an edge or at a vertex become
  separate shells (``non_manifold = "separate"``, each place noted); coplanar faces paired
  across an edge are merged; vertices where the surface goes straight on (within eps) are removed; each
  shell gets its own vertices (one per fan of faces around a point). Faces of two facets with
  the same point cycles (slivers where nearly coplanar facets cross within eps) count once, or
  not at all where they lie back to back (noted). The shells are
  :class:`~cityseam.union.walk_faces.WalkPolyhedron` (triangles that always use every face vertex).

``non_manifold = "bridge"`` closes each contact with a small box one grid step wide where it is
axis-aligned (vertex contacts and edges along x, y or z) and walks again; a sloped contact edge
raises UnionFailed (a bridge across it would not lie on the grid).

Limits: a polyhedron lying in an enclosed void of the others comes out as its own shell (the
void is not filled around it); an outer boundary that touches itself only at a vertex, with
interiors joined elsewhere, may lose the part beyond the vertex (never met in city data).

Modules: this one holds the walk (the facets, their arrangements, the wavefront) and the entry
points; :mod:`.walk3d_planes` the points registry and the plane geometry both use;
:mod:`.walk3d_general_shells` the post-processing into shells (:class:`GeneralUnion`).
"""
from __future__ import annotations

import math
from typing import Optional

import numpy as np

from cityseam.core.model import Polyhedron
from cityseam.core.tolerances import Tolerances

from . import UnionFailed
from .walk3d_general_shells import GeneralUnion, finish
from .walk3d_planes import ANG, TWO_PI, Arrangement, Facet, Points, area2, basis, cross3, inside2, inside_py, newell

__all__ = ["unite_polyhedra", "unite_polyhedra_detail", "GeneralUnion", "as_grid_prism", "NON_MANIFOLD"]

NON_MANIFOLD = ("separate", "bridge")
_SMALL = 24  # facets with at most this many edges are tested in plain Python
_RAYS = (np.array([0.5773502691896258, 0.3332443217, 0.7453559924999299]),
         np.array([-0.2672612419124244, 0.8017837257372732, 0.5345224838248488]),
         np.array([0.8164965809277261, -0.4082482904638631, 0.4082482904638630]))


class Walker:
    """The wavefront walk over the facets of the input polyhedra (see the module docstring): the
    facets with their planes and boxes, each facet's arrangement (built when the walk first needs
    it) and the walk from site to site."""

    def __init__(self, polys: list[Polyhedron], tol: Tolerances, eps_factor: float = 1e-3) -> None:
        self.tol = tol
        self.eps = eps = max(tol.precision * eps_factor, 1e-9)
        self.pts = Points(eps)
        self.notes: list[str] = []
        self.facets: list[Facet] = []
        self.poly_facets: list[list[int]] = []
        for k, poly in enumerate(polys):
            self._add_poly(k, poly)
        F = len(self.facets)
        self.N = np.array([f.n for f in self.facets]).reshape(F, 3)
        self.C = np.array([f.c for f in self.facets])
        self.POLY = np.array([f.poly for f in self.facets], np.int64)
        lo, hi = [], []
        for f in self.facets:
            p = self.pts.many([i for lp in f.loops for i in lp])
            lo.append(p.min(axis=0) - eps)
            hi.append(p.max(axis=0) + eps)
        self.LO = np.array(lo).reshape(F, 3)
        self.HI = np.array(hi).reshape(F, 3)
        self.n_polys = len(polys)
        self.PLO = np.array([self.LO[fs].min(axis=0) if fs else np.full(3, np.inf) for fs in self.poly_facets])
        self.PHI = np.array([self.HI[fs].max(axis=0) if fs else np.full(3, -np.inf) for fs in self.poly_facets])
        # facet vertices padded to K (first vertex repeated), for vectorised plane-side tests
        K = min(_SMALL, max((sum(len(lp) for lp in f.loops) for f in self.facets), default=3))
        self.VP = np.empty((F, K, 3))
        self.BIG = np.zeros(F, bool)
        for i, f in enumerate(self.facets):
            ids = [j for lp in f.loops for j in lp]
            if len(ids) > K:
                self.BIG[i] = True
                ids = ids[:K]
            ids = ids + [ids[0]] * (K - len(ids))
            self.VP[i] = self.pts.many(ids)
        self._order = np.argsort(self.LO[:, 0], kind="stable")
        self._lo_sorted = self.LO[self._order, 0]
        self._cand: dict = {}
        self._echain: dict = {}
        self._pair: dict = {}
        self._arr: dict = {}
        self._raw: list = []
        self._refine: Optional[dict] = None

    def face_cycles(self, h: int, fi: int) -> list:
        """Cycles (outer first; lists of point ids) of face fi of facet h's arrangement."""
        return self._arr[h].faces[fi]

    # -- input polyhedra to facets
    def _add_poly(self, k: int, poly: Polyhedron) -> None:
        tol, eps = self.tol, self.eps
        V = np.asarray(poly.vertices, np.float64).reshape(-1, 3)
        if not np.all(np.isfinite(V)):
            raise UnionFailed(f"polyhedron {k}: vertex coordinates are not finite")
        V = np.round(V / tol.precision) * tol.precision
        ids = [self.pts.add(p) for p in V]
        faces = []
        for fi, face in enumerate(poly.faces):
            loops = []
            for lp in face:
                q = [ids[int(i)] for i in np.asarray(lp, np.int64)]
                q = [a for j, a in enumerate(q) if a != q[j - 1]] if len(q) > 1 else q
                if len(q) >= 3:
                    loops.append(q)
                elif loops == [] and len(q) < 3:
                    raise UnionFailed(f"polyhedron {k}, face {fi}: its outer loop collapses on the "
                                      f"{tol.precision} m grid")
            if loops:
                faces.append(loops)
        # closed: every directed edge once, its reverse once
        use: dict = {}
        for face in faces:
            for lp in face:
                for j in range(len(lp)):
                    e = (lp[j], lp[(j + 1) % len(lp)])
                    use[e] = use.get(e, 0) + 1
        bad = [e for e, c in use.items() if c != 1 or use.get((e[1], e[0]), 0) != 1]
        if bad:
            p = self.pts.get(bad[0][0])
            raise UnionFailed(f"polyhedron {k} is not closed and 2-manifold on the {tol.precision} m grid "
                              f"({len(bad)} bad edge use(s), e.g. at ({p[0]:.3f}, {p[1]:.3f}, {p[2]:.3f}) m)")
        vol = 0.0
        for face in faces:
            for lp in face:
                p = self.pts.many(lp)
                vol += float(np.einsum("j,ij->", p[0], np.cross(p[1:-1], p[2:]))) / 6.0
        if not vol > 0:
            if vol < 0:
                faces = [[lp[::-1] for lp in face] for face in faces]
                self.notes.append(f"polyhedron {k} was inside out (negative volume): its faces were turned round")
            else:
                raise UnionFailed(f"polyhedron {k} has no volume on the {tol.precision} m grid")
        mine = []
        for fi, face in enumerate(faces):
            P = [self.pts.many(lp) for lp in face]
            nv = newell(P[0])
            for h in P[1:]:
                nv = nv + newell(h)
            ln = float(np.linalg.norm(nv))
            if ln <= eps * eps:
                raise UnionFailed(f"polyhedron {k}, face {fi} has no area on the {tol.precision} m grid")
            n = nv / ln
            allp = np.concatenate(P)
            c = float(np.mean(allp @ n))
            if float(np.abs(allp @ n - c).max()) > 0.25 * eps:
                tris = self._triangulate(face)
                self.notes.append(f"polyhedron {k}, face {fi} is not planar on the grid: split into "
                                  f"{len(tris)} triangles")
                for t in tris:
                    p = self.pts.many(t)
                    nv = np.cross(p[1] - p[0], p[2] - p[0])
                    ln = float(np.linalg.norm(nv))
                    if ln <= eps * eps:
                        continue
                    mine.append(self._facet(k, [list(t)], nv / ln))
            else:
                mine.append(self._facet(k, face, n))
        self.poly_facets.append(list(range(len(self.facets), len(self.facets) + len(mine))))
        self.facets += mine

    def _triangulate(self, face):
        import mapbox_earcut as earcut

        P = [self.pts.many(lp) for lp in face]
        nv = newell(P[0])
        n = nv / np.linalg.norm(nv)
        u, v = basis(n)
        allp = np.concatenate(P)
        idx = [i for lp in face for i in lp]
        uv = np.stack([allp @ u, allp @ v], axis=1)
        ends = np.cumsum([len(lp) for lp in face]).astype(np.uint32)
        tri = np.asarray(earcut.triangulate_float64(uv, ends), np.int64).reshape(-1, 3)
        out = []
        for t in tri:
            a, b, c = uv[t]
            cr = (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0])
            t = t if cr > 0 else t[[0, 2, 1]]
            out.append([idx[int(i)] for i in t])
        return out

    def _facet(self, k, loops, n) -> Facet:
        u, v = basis(n)
        P = self.pts.many([i for lp in loops for i in lp])
        c = float(np.mean(P @ n))
        A, B = [], []
        for lp in loops:
            p = self.pts.many(lp)
            q = np.stack([p @ u, p @ v], axis=1)
            A.append(q)
            B.append(np.roll(q, -1, axis=0))
        A, B = np.concatenate(A), np.concatenate(B)
        E = [tuple(r) for r in np.column_stack([A, B]).tolist()] if len(A) <= _SMALL else None
        ids = [i for lp in loops for i in lp]
        nxt, s0 = [], 0
        for lp in loops:
            m = len(lp)
            nxt += [s0 + (j + 1) % m for j in range(m)]
            s0 += m
        return Facet(k, [list(lp) for lp in loops], n, c, u, v, A, B, E, ids, P, np.asarray(nxt, np.int64))

    # -- geometric queries
    def inside(self, k: int, p) -> int:
        f = self.facets[k]
        u, v = f.u, f.v
        qx = p[0] * u[0] + p[1] * u[1] + p[2] * u[2]
        qy = p[0] * v[0] + p[1] * v[1] + p[2] * v[2]
        if f.E is not None:
            return inside_py(float(qx), float(qy), f.E, self.eps)
        return inside2(np.array([qx, qy]), f.A2, f.B2, self.eps)

    def cand(self, h: int) -> np.ndarray:
        """Facets (any polyhedron, h excluded) whose bounding boxes overlap h's, ascending."""
        r = self._cand.get(h)
        if r is None:
            lo, hi = self.LO[h], self.HI[h]
            j = self._order[:int(np.searchsorted(self._lo_sorted, hi[0], side="right"))]
            m = np.all(self.LO[j] <= hi, axis=1) & np.all(self.HI[j] >= lo, axis=1)
            r = np.sort(j[m])
            r = r[r != h]
            self._cand[h] = r
        return r

    def coplanar(self, h: int, g: int) -> bool:
        if float(np.linalg.norm(cross3(self.N[h], self.N[g]))) > 1e-9:
            return False
        f = self.facets[g]
        p = self.pts.many([i for lp in f.loops for i in lp])
        return bool(np.abs(p @ self.N[h] - self.C[h]).max() <= self.eps)

    def _split(self, i0: int, i1: int, excl: tuple, near: np.ndarray) -> list[int]:
        """Point ids from i0 to i1: the segment cut where facets of other polyhedra meet it."""
        eps = self.eps
        P0, P1 = self.pts.get(i0), self.pts.get(i1)
        lo, hi = np.minimum(P0, P1), np.maximum(P0, P1)
        pl = self.POLY[near]
        ks = near[(pl != excl[0]) & (pl != excl[-1])]
        if len(ks):
            ks = ks[np.all(self.LO[ks] <= hi, axis=1) & np.all(self.HI[ks] >= lo, axis=1)]
        if not len(ks):
            return [i0, i1]
        dA = self.N[ks] @ P0 - self.C[ks]
        dB = self.N[ks] @ P1 - self.C[ks]
        D = P1 - P0
        L = float(np.linalg.norm(D))
        cuts = []
        cross = ((dA > eps) & (dB < -eps)) | ((dA < -eps) & (dB > eps))
        for k, a, b in zip(ks[cross].tolist(), dA[cross].tolist(), dB[cross].tolist()):
            t = a / (a - b)
            p = P0 + t * D
            if self.inside(k, p) >= 0:
                cuts.append((t, p))
        inpl = (np.abs(dA) <= eps) & (np.abs(dB) <= eps)
        for k in ks[inpl].tolist():
            f = self.facets[k]
            p0 = np.array([P0 @ f.u, P0 @ f.v])
            p1 = np.array([P1 @ f.u, P1 @ f.v])
            r = p1 - p0
            A, B = f.A2, f.B2
            s = B - A
            den = r[0] * s[:, 1] - r[1] * s[:, 0]
            w0 = A - p0
            ok = np.abs(den) > 1e-14 * (L * L + 1e-30)
            with np.errstate(divide="ignore", invalid="ignore"):
                t = (w0[:, 0] * s[:, 1] - w0[:, 1] * s[:, 0]) / den
                w = (w0[:, 0] * r[1] - w0[:, 1] * r[0]) / den
            sl = np.sqrt(np.einsum("ij,ij->i", s, s))
            tol_w = eps / np.where(sl > 0, sl, 1.0)
            good = ok & (t > 0) & (t < 1) & (w >= -tol_w) & (w <= 1 + tol_w)
            for tt in t[good].tolist():
                cuts.append((tt, P0 + tt * D))
            # vertices of k on the open segment (collinear overlaps, touches)
            tv = (w0 @ r) / (L * L)
            near_ = (tv > 0) & (tv < 1)
            if near_.any():
                foot = p0 + tv[:, None] * r
                dist = np.linalg.norm(A - foot, axis=1)
                for tt in tv[near_ & (dist <= eps)].tolist():
                    cuts.append((tt, P0 + tt * D))
        if not cuts:
            return [i0, i1]
        cuts.sort(key=lambda c: c[0])
        out = [i0]
        for _t, p in cuts:
            q = self.pts.add(p)
            if q != out[-1] and q != i1:
                out.append(q)
        out.append(i1)
        return out

    def edge_chain(self, h: int, a: int, b: int) -> list[int]:
        P = self.facets[h].poly
        key = (P, min(a, b), max(a, b))
        ch = self._echain.get(key)
        if ch is None:
            ch = self._echain[key] = self._split(key[1], key[2], (P,), self.cand(h))
        return ch if a == key[1] else ch[::-1]

    def _plane_hits(self, f: int, n: np.ndarray, c: float):
        """Where facet f's boundary meets the plane n.x = c: [(point id or -1, (x, y, z))].

        Vertices on the plane (within eps) by id; crossings of edges, computed from the edge's
        ends in id order (the same float for every facet sharing the edge), not registered yet.
        """
        eps = self.eps
        F = self.facets[f]
        d = F.P @ n - c
        dn = d[F.nxt]
        ids = F.ids
        xyz = self.pts.xyz
        out = [(ids[j], xyz[ids[j]]) for j in np.flatnonzero(np.abs(d) <= eps).tolist()]
        cr = np.flatnonzero(((d > eps) & (dn < -eps)) | ((d < -eps) & (dn > eps)))
        for j in cr.tolist():
            jn = int(F.nxt[j])
            a, b, da, db = ids[j], ids[jn], float(d[j]), float(dn[j])
            if a > b:
                a, b, da, db = b, a, db, da
            Pa, Pb = xyz[a], xyz[b]
            t = da / (da - db)
            out.append((-1, (Pa[0] + t * (Pb[0] - Pa[0]), Pa[1] + t * (Pb[1] - Pa[1]), Pa[2] + t * (Pb[2] - Pa[2]))))
        return out

    def pair_chains(self, h: int, g: int) -> list[list[int]]:
        """The segments where facets h and g (other polyhedra, not coplanar) meet, cut: id chains."""
        key = (min(h, g), max(h, g))
        r = self._pair.get(key)
        if r is not None:
            return r
        h, g = key
        eps = self.eps
        self._pair[key] = []
        for a, b in ((g, h), (h, g)):
            dd = self.facets[a].P @ self.N[b] - self.C[b]
            if dd.min() > eps or dd.max() < -eps:
                return []
        d = cross3(self.N[h], self.N[g])
        ln = math.sqrt(float(d @ d))
        if ln <= 1e-12:
            return []
        d = d / ln
        hg = self._plane_hits(g, self.N[h], self.C[h])
        hh = self._plane_hits(h, self.N[g], self.C[g])
        if not hg or not hh:
            return []
        sg = [p[0] * d[0] + p[1] * d[1] + p[2] * d[2] for _, p in hg]
        sh = [p[0] * d[0] + p[1] * d[1] + p[2] * d[2] for _, p in hh]
        if min(sg) > max(sh) - eps or min(sh) > max(sg) - eps:
            return []  # the two facets' stretches of the line do not overlap
        ids = sorted({i if i >= 0 else self.pts.add(p) for i, p in hg + hh})
        if len(ids) < 2:
            return []
        s = self.pts.many(ids) @ d
        order = np.argsort(s, kind="stable")
        ids = [ids[i] for i in order]
        P = self.pts.many(ids)
        chains, cur = [], None
        for j in range(len(ids) - 1):
            mid = 0.5 * (P[j] + P[j + 1])
            if self.inside(h, mid) >= 0 and self.inside(g, mid) >= 0:
                if cur is None:
                    cur = [ids[j]]
                cur.append(ids[j + 1])
            elif cur is not None:
                chains.append(cur)
                cur = None
        if cur is not None:
            chains.append(cur)
        excl = (self.facets[h].poly, self.facets[g].poly)
        near = self.cand(h)
        out = []
        for ch in chains:
            full = [ch[0]]
            for a, b in zip(ch[:-1], ch[1:]):
                full += self._split(a, b, excl, near)[1:]
            out.append(full)
        self._pair[key] = out
        return out

    # -- arrangements
    def arrangement(self, h: int) -> Arrangement:
        """The faces of facet h's arrangement (built on first use, from the refined segments)."""
        arr = self._arr.get(h)
        if arr is not None:
            return arr
        if self._refine is None:
            self._prepare()
        segs_raw, inside_raw = self._raw[h]
        segs: dict = {}
        for key in segs_raw:
            ch = self._refine.get(key, key)
            for x, y in zip(ch[:-1], ch[1:]):
                segs[(min(x, y), max(x, y))] = None
        inside_dir: set = set()
        for x, y in inside_raw:
            ch = self._refine.get((min(x, y), max(x, y)))
            if ch is None:
                inside_dir.add((x, y))
                continue
            if ch[0] != x:
                ch = ch[::-1]
            inside_dir.update(zip(ch[:-1], ch[1:]))
        arr = self._arr[h] = self._faces(self.facets[h], list(segs), inside_dir)
        return arr

    def _prepare(self) -> None:
        """Segments of every facet, then each segment cut at every point lying on it (within eps).

        Points are made while the segments are; a point one computation puts on a segment that
        another computation of the same place did not cut (nearly coplanar facets, collinear
        overlaps) would leave the facets' arrangements different along it. Cutting every unique
        segment at all points on it, once, gives every facet the same pieces.
        """
        from scipy.spatial import cKDTree

        self._raw = [self._segments(h) for h in range(len(self.facets))]
        keys = list({k: None for segs, _ in self._raw for k in segs})
        self._refine = {}
        if not keys:
            return
        X = np.array(self.pts.xyz, np.float64).reshape(-1, 3)
        K = np.array(keys, np.int64)
        used = np.unique(K)  # points on segments (the registry also holds unused breakpoints)
        PA, PB = X[K[:, 0]], X[K[:, 1]]
        D = PB - PA
        L2 = np.einsum("ij,ij->i", D, D)
        eps = self.eps
        near = cKDTree(X[used]).query_ball_point(0.5 * (PA + PB), 0.5 * np.sqrt(L2) + eps)
        for i, lst in enumerate(near):
            if len(lst) <= 2:
                continue
            c = used[np.asarray(lst, np.int64)]
            c = c[(c != K[i, 0]) & (c != K[i, 1])]
            if not len(c):
                continue
            t = (X[c] - PA[i]) @ D[i] / L2[i]
            foot = PA[i] + t[:, None] * D[i]
            dist2 = np.einsum("ij,ij->i", X[c] - foot, X[c] - foot)
            m = (t > 0) & (t < 1) & (dist2 <= eps * eps)
            if m.any():
                o = np.argsort(t[m], kind="stable")
                self._refine[keys[i]] = [int(K[i, 0])] + c[m][o].tolist() + [int(K[i, 1])]

    def _segments(self, h: int):
        """Facet h's segments before refinement: (list of (a, b) with a < b, directed boundary pieces)."""
        f = self.facets[h]
        segs: dict = {}
        inside_dir: set = set()
        for lp in f.loops:
            m = len(lp)
            for j in range(m):
                ch = self.edge_chain(h, lp[j], lp[(j + 1) % m])
                for x, y in zip(ch[:-1], ch[1:]):
                    segs[(min(x, y), max(x, y))] = None
                    inside_dir.add((x, y))
        cands = self.cand(h)
        cands = cands[self.POLY[cands] != f.poly]
        if len(cands):
            # a loose side test first (2 eps: never rejects what pair_chains would keep)
            e2 = 2.0 * self.eps
            dg = self.VP[cands] @ self.N[h] - self.C[h]
            dh = self.VP[h] @ self.N[cands].T - self.C[cands]
            keep = ((dg.min(axis=1) <= e2) & (dg.max(axis=1) >= -e2)) | self.BIG[cands]
            keep &= ((dh.min(axis=0) <= e2) & (dh.max(axis=0) >= -e2)) | self.BIG[h]
            cands = cands[keep]
        for g in cands.tolist():
            if self.coplanar(h, g):
                for lp in self.facets[g].loops:
                    m = len(lp)
                    for j in range(m):
                        ch = self.edge_chain(g, lp[j], lp[(j + 1) % m])
                        P = self.pts.many(ch)
                        for i, (x, y) in enumerate(zip(ch[:-1], ch[1:])):
                            if (min(x, y), max(x, y)) not in segs and self.inside(h, 0.5 * (P[i] + P[i + 1])) >= 0:
                                segs[(min(x, y), max(x, y))] = None
            else:
                for ch in self.pair_chains(h, g):
                    for x, y in zip(ch[:-1], ch[1:]):
                        if x != y:
                            segs[(min(x, y), max(x, y))] = None
        return list(segs), inside_dir

    def _faces(self, f: Facet, segs, inside_dir) -> Arrangement:
        arr = Arrangement()
        vid = sorted({i for s in segs for i in s})
        P = self.pts.many(vid)
        xy = {i: (float(p @ f.u), float(p @ f.v)) for i, p in zip(vid, P)}
        out: dict = {}
        for a, b in segs:
            out.setdefault(a, []).append(b)
            out.setdefault(b, []).append(a)
        pos: dict = {}
        for a, nb in out.items():
            ax, ay = xy[a]
            nb.sort(key=lambda b: math.atan2(xy[b][1] - ay, xy[b][0] - ax))
            for j, b in enumerate(nb):
                pos[(a, b)] = j
        seen: set = set()
        cycles = []
        for a, b in sorted(pos):
            if (a, b) in seen:
                continue
            cyc = []
            x, y = a, b
            while (x, y) not in seen:
                seen.add((x, y))
                cyc.append(x)
                nb = out[y]
                z = nb[(pos[(y, x)] - 1) % len(nb)]
                x, y = y, z
            cycles.append(cyc)
        faces, holes = [], []
        for cyc in cycles:
            cyc = _drop_spurs(cyc, arr.spurs)
            if len(cyc) < 3:
                continue
            q = [xy[i] for i in cyc]
            ar = area2(q)
            n = len(cyc)
            outside = any((cyc[(j + 1) % n], cyc[j]) in inside_dir and (cyc[j], cyc[(j + 1) % n]) not in inside_dir
                          for j in range(n))
            if outside:
                continue
            if ar > 0:
                faces.append((ar, cyc, q))
            elif ar < 0:
                holes.append((cyc, q))
        faces.sort(key=lambda t: t[1][0])
        face_loops = [[cyc] for _, cyc, _ in faces]
        eps = self.eps
        faces = [(ar, cyc, np.array(q)) for ar, cyc, q in faces]
        for cyc, q in holes:
            best, best_ar = None, None
            pt = np.array(q[0])
            for k, (ar, _, fq) in enumerate(faces):
                if best_ar is not None and ar >= best_ar:
                    continue
                if pt[0] < fq[:, 0].min() or pt[0] > fq[:, 0].max() or pt[1] < fq[:, 1].min() or pt[1] > fq[:, 1].max():
                    continue
                if inside2(pt, fq, np.roll(fq, -1, axis=0), 0.1 * eps) == 1:
                    best, best_ar = k, ar
            if best is not None:
                face_loops[best].append(cyc)
        arr.faces = face_loops
        for k, loops in enumerate(face_loops):
            for cyc in loops:
                n = len(cyc)
                for j in range(n):
                    arr.he_face[(cyc[j], cyc[(j + 1) % n])] = k
        return arr

    # -- classification (for the starts)
    def interior_point(self, h: int, loops) -> Optional[np.ndarray]:
        import mapbox_earcut as earcut

        f = self.facets[h]
        P = self.pts.many([i for lp in loops for i in lp])
        uv = np.stack([P @ f.u, P @ f.v], axis=1)
        ends = np.cumsum([len(lp) for lp in loops]).astype(np.uint32)
        tri = np.asarray(earcut.triangulate_float64(uv, ends), np.int64).reshape(-1, 3)
        if not len(tri):
            return None
        a, b, c = uv[tri[:, 0]], uv[tri[:, 1]], uv[tri[:, 2]]
        ar = np.abs((b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0]))
        k = int(np.argmax(ar))
        if ar[k] <= self.eps ** 2:
            return None
        q = (a[k] + b[k] + c[k]) / 3.0
        return f.c * f.n + q[0] * f.u + q[1] * f.v

    def _in_poly(self, Q: int, p: np.ndarray, nh: np.ndarray) -> str:
        fs = np.asarray(self.poly_facets[Q], np.int64)
        d = self.N[fs] @ p - self.C[fs]
        for k in fs[np.abs(d) <= self.eps].tolist():
            if self.inside(k, p) >= 0:
                return "same" if float(self.N[k] @ nh) > 0 else "opp"
        for r in _RAYS:
            den = self.N[fs] @ r
            with np.errstate(divide="ignore", invalid="ignore"):
                t = -d / den
            hit = (np.abs(den) > 1e-12) & (t > 0)
            count, clean = 0, True
            for k, tt in zip(fs[hit].tolist(), t[hit].tolist()):
                s = self.inside(k, p + tt * r)
                if s == 0:
                    clean = False
                    break
                count += s > 0
            if clean:
                return "in" if count % 2 else "out"
        raise UnionFailed("a point could not be classified against a polyhedron (every ray grazed an edge)")

    def exterior(self, h: int, loops) -> bool:
        p = self.interior_point(h, loops)
        if p is None:
            return False
        P = self.facets[h].poly
        near = np.flatnonzero(np.all(self.PLO <= p, axis=1) & np.all(self.PHI >= p, axis=1))
        for Q in near.tolist():
            if Q == P:
                continue
            s = self._in_poly(Q, p, self.N[h])
            if s == "in" or s == "opp" or (s == "same" and Q < P):
                return False
        return True

    # -- the walk
    def walk(self, max_steps: int):
        visited: set = set()
        emitted: list = []
        steps = 0
        polys_reached: set = set()
        best_v = []
        for P, fs in enumerate(self.poly_facets):
            if not fs:
                continue
            v = max(self.pts.xyz[i] for h in fs for lp in self.facets[h].loops for i in lp)
            best_v.append((v, -P))
        for _, negP in sorted(best_v, reverse=True):
            P = -negP
            if P in polys_reached:
                continue
            fs = sorted(self.poly_facets[P], key=lambda h: (-self.N[h, 0], -self.N[h, 2], -self.N[h, 1], h))
            done = False
            for h in fs:
                arr = self.arrangement(h)
                for fi, loops in enumerate(arr.faces):
                    if (h, fi) in visited or not self.exterior(h, loops):
                        continue
                    # outside every other polyhedron is not enough: the face may bound an enclosed
                    # void (a courtyard closed by another part). The walk from it goes round the
                    # void only (it never crosses the solid), a closed surface of negative volume:
                    # taken back (its faces stay visited) and the polyhedron not counted as reached
                    n0, reached = len(emitted), set()
                    steps = self._walk_from((h, fi), visited, emitted, reached, steps, max_steps)
                    if self._signed_volume(emitted[n0:]) > 0:
                        polys_reached |= reached
                        done = True
                        break
                    del emitted[n0:]
                if done:
                    break
        return emitted, steps

    def _signed_volume(self, faces) -> float:
        """Signed volume (m^3) enclosed by the walked faces [(facet, face)] (a closed surface)."""
        X = self.pts.xyz
        vol = 0.0
        for h, fi in faces:
            for cyc in self._arr[h].faces[fi]:
                p = np.array([X[i] for i in cyc], np.float64)
                vol += float(np.einsum("j,ij->", p[0], np.cross(p[1:-1], p[2:]))) / 6.0
        return vol

    def _walk_from(self, start, visited, emitted, reached, steps, max_steps):
        stack = []

        def emit(h, fi):
            visited.add((h, fi))
            emitted.append((h, fi))
            reached.add(self.facets[h].poly)
            loops = self._arr[h].faces[fi]
            for cyc in reversed(loops):
                n = len(cyc)
                for j in range(n - 1, -1, -1):
                    stack.append((h, cyc[j], cyc[(j + 1) % n]))

        emit(*start)
        eps = self.eps
        while stack:
            steps += 1
            if steps > max_steps:
                raise UnionFailed(f"the 3D walk took more than {max_steps} steps (endless loop?)")
            h, a, b = stack.pop()
            Pa, Pb = self.pts.get(a), self.pts.get(b)
            dv = Pb - Pa
            dn = dv / np.linalg.norm(dv)
            nh = self.N[h]
            wF = cross3(nh, dn)
            ks = np.concatenate([[h], self.cand(h)])
            on = (np.abs(self.N[ks] @ Pa - self.C[ks]) <= eps) & (np.abs(self.N[ks] @ Pb - self.C[ks]) <= eps)
            mid = 0.5 * (Pa + Pb)
            best = None
            seen_c = []
            for k in ks[on].tolist():
                if k != h and self.inside(k, mid) < 0:
                    continue
                arr = self.arrangement(k)
                nk = self.N[k]
                # only faces running the edge b -> a can continue the surface with its orientation;
                # in exact arithmetic the first face met is always one of them, and where nearly
                # coplanar facets cross within eps one running a -> b may come first: passed over
                fi = arr.he_face.get((b, a))
                if fi is None:
                    continue
                w = cross3(nk, -dn)
                th = math.atan2(float(w @ nh), float(w @ wF))
                if th < 0:
                    th += TWO_PI
                if th < ANG or th > TWO_PI - ANG:
                    th = TWO_PI
                seen_c.append((th, k, fi))
                if best is None or th < best[0] - ANG or (abs(th - best[0]) <= ANG and k < best[1]):
                    best = (th, k, fi)
            if best is None:
                self.debug = (h, a, b, [])
                raise UnionFailed("the 3D walk found no face across the edge from ({:.3f}, {:.3f}, {:.3f}) to "
                                  "({:.3f}, {:.3f}, {:.3f}) m (inconsistent arrangement)".format(*Pa, *Pb))
            th, k, fi = best
            if (k, fi) not in visited:
                emit(k, fi)
        return steps


def _drop_spurs(cyc: list, spurs: set) -> list:
    """Remove back-and-forth steps (a -> b -> a) from a cycle (dangling segments)."""
    changed = True
    while changed and len(cyc) >= 3:
        changed = False
        n = len(cyc)
        for j in range(n):
            if cyc[(j + 2) % n] == cyc[j]:
                a, b = cyc[j], cyc[(j + 1) % n]
                spurs.add((min(a, b), max(a, b)))
                k = (j + 1) % n
                keep = [cyc[i] for i in range(n) if i != k and i != (j + 2) % n]
                cyc = keep
                changed = True
                break
    return cyc


# ---- bridges -------------------------------------------------------------------------------------

def _box(lo, hi) -> Polyhedron:
    x0, y0, z0 = lo
    x1, y1, z1 = hi
    V = np.array([[x0, y0, z0], [x1, y0, z0], [x1, y1, z0], [x0, y1, z0],
                  [x0, y0, z1], [x1, y0, z1], [x1, y1, z1], [x0, y1, z1]], np.float64)
    F = [[0, 3, 2, 1], [4, 5, 6, 7], [0, 1, 5, 4], [1, 2, 6, 5], [2, 3, 7, 6], [3, 0, 4, 7]]
    return Polyhedron(V, [[np.array(f, np.int64)] for f in F])


def _bridges(places, step: float, half: float = None) -> list[Polyhedron]:
    """Bridge boxes over each axis-aligned contact (places in metres): a cube centred on a vertex,
    a bar along an edge, both reaching ``half`` (m, default one grid ``step``) past the contact on
    every side (the same rule and width as walk3d's bridges: cityseam.union.walk3d.bridge_steps).
    Raises UnionFailed for a sloped edge (a bar along it would not lie on the grid)."""
    half = step if half is None else half
    out = []
    for pl in places:
        if pl[0] == "vertex":
            p = np.asarray(pl[1])
            out.append(_box(p - half, p + half))
            continue
        a, b = np.asarray(pl[1]), np.asarray(pl[2])
        d = np.abs(b - a)
        if np.count_nonzero(d > 0.5 * step) != 1:
            raise UnionFailed("non_manifold = 'bridge': the parts touch along a sloped edge from "
                              "({:.3f}, {:.3f}, {:.3f}) to ({:.3f}, {:.3f}, {:.3f}) m; a bridge across it would not "
                              "lie on the grid (use 'separate')".format(*a, *b))
        out.append(_box(np.minimum(a, b) - half, np.maximum(a, b) + half))
    return out


# ---- API -----------------------------------------------------------------------------------------

def unite_polyhedra_detail(polys: list[Polyhedron], tol: Tolerances, non_manifold: str = "separate",
                           max_steps: Optional[int] = None, bridge_width: Optional[float] = None) -> GeneralUnion:
    """The boundary of the union of closed planar-faced polyhedra, with volume, area, notes, places.

    polys: closed outward polyhedra (vertices (n,3) metres, faces as loops; see Polyhedron).
    bridge_width (m): the width of the bridges of non_manifold = "bridge", as walk3d's
    (cityseam.union.walk3d.bridge_steps: at least 20 grid steps).
    Raises UnionFailed (bad input named by index, an endless walk, an inconsistency).
    """
    if non_manifold not in NON_MANIFOLD:
        raise UnionFailed(f"non_manifold = {non_manifold!r}: allowed {NON_MANIFOLD}")
    res = _unite(polys, tol, max_steps)
    if non_manifold == "bridge" and res.places:
        from .walk3d import bridge_steps

        half = bridge_steps(bridge_width, tol.precision) * tol.precision
        extra = _bridges(res.places, tol.precision, half)
        res2 = _unite(list(polys) + extra, tol, max_steps)
        if res2.places:
            raise UnionFailed(f"non_manifold = 'bridge': {len(res2.places)} contact(s) remain after bridging")
        n_in = len(polys)
        res2.shell_labels = [[k for k in lab if k < n_in] for lab in res2.shell_labels]
        res2.notes = [n.replace("non-manifold", "bridged non-manifold").replace(
            "kept as separate shells", f"closed by a bridge {2 * half:.3f} m wide") for n in res.notes
            if "non-manifold" in n] + [n for n in res2.notes if "polyhedron " not in n or int(
                n.split()[1].rstrip(",")) < n_in]
        return res2
    return res


def _unite(polys, tol, max_steps) -> GeneralUnion:
    W = Walker(list(polys), tol)
    if max_steps is None:
        n_edges = sum(len(lp) for f in W.facets for lp in f.loops)
        max_steps = 200 * n_edges + 10000
    emitted, steps = W.walk(max_steps)
    res = finish(W, emitted, tol)
    res.steps = steps
    return res


def unite_polyhedra(polys: list[Polyhedron], tol: Tolerances, non_manifold: str = "separate",
                    max_steps: Optional[int] = None, bridge_width: Optional[float] = None) -> list[Polyhedron]:
    """Closed, outward, 2-manifold shells of the external boundary of the union of ``polys``.

    Coplanar adjacent faces are merged into one planar face (with holes where needed); enclosed
    voids are left out. non_manifold: "separate" (parts touching only along an edge or at a
    vertex stay separate shells) or "bridge" (each axis-aligned contact closed by a box reaching
    bridge_width / 2 past it, see :func:`unite_polyhedra_detail`). max_steps bounds the walk
    (default 200 x the input edges + 10,000). Raises UnionFailed. See :func:`unite_polyhedra_detail`
    for volume, area and the notes.
    """
    return unite_polyhedra_detail(polys, tol, non_manifold, max_steps, bridge_width).polyhedra


def as_grid_prism(poly: Polyhedron, tol: Tolerances):
    """The polyhedron as a walk3d GridPrism when it is a vertical prism (one floor, one roof, walls), else None."""
    from .walk2d import to_grid
    from .walk3d import GridPrism

    V = np.asarray(poly.vertices, np.float64).reshape(-1, 3)
    if not len(V):
        return None
    z = np.unique(V[:, 2])
    if len(z) != 2:
        return None
    z0, z1 = float(z[0]), float(z[1])
    tops, bottoms, walls = [], [], 0
    for face in poly.faces:
        idx = np.concatenate([np.asarray(lp, np.int64) for lp in face])
        zz = V[idx, 2]
        if np.all(zz == z1):
            tops.append(face)
        elif np.all(zz == z0):
            bottoms.append(face)
        elif len(face) == 1 and len(face[0]) == 4:
            q = V[np.asarray(face[0], np.int64)]
            lo, hi = q[q[:, 2] == z0], q[q[:, 2] == z1]
            if len(lo) != 2 or len(hi) != 2:
                return None
            if {tuple(r) for r in lo[:, :2]} != {tuple(r) for r in hi[:, :2]}:
                return None
            walls += 1
        else:
            return None
    if len(tops) != 1 or len(bottoms) != 1:
        return None
    top, bot = tops[0], bottoms[0]
    if walls != sum(len(lp) for lp in top):
        return None
    key = lambda face: sorted(tuple(sorted(map(tuple, V[np.asarray(lp, np.int64), :2]))) for lp in face)  # noqa: E731
    if key(top) != key(bot):
        return None
    rings = []
    for lp in top:
        g = to_grid(V[np.asarray(lp, np.int64), :2], tol)
        rings.append(g)
    from cityseam.core.geometry import ring_area

    if ring_area(rings[0].astype(float)) <= 0:
        return None
    return GridPrism(rings, z0, z1)
