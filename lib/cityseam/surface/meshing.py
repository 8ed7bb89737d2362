"""Meshing the 2D domains (step 3 of :mod:`cityseam.surface.build`).

A domain is the terrain (in xy) or one planar building face (in its own u, v basis), bounded by
loops of curves whose points are fixed. The domains' mesher inputs are made in one pass, meshed
with :mod:`cityseam.mesh2d.tri2d` ("cdt", in this process) or with Netgen's 2D mesher in child
processes (:func:`mesh_domains_job`); faces Netgen fails on get an ear clipping.

Shapes: uv (n,2) float64 domain coordinates (m); triangles (t,3) int64 local indices.
"""
from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from itertools import chain, repeat

import numpy as np

from cityseam import native
from cityseam.core.geometry import row_dots
from cityseam.core.model import Cancelled, CitySeamError
from cityseam.surface.curves import curve_ends, inner_ids, runs

NETGEN_TRIANGULATOR = "netgen.geom2d"


def mesh_domains_job(arrays: dict, params: dict) -> dict:
    """Child-process entry: mesh several 2D domains with fixed boundary points (Netgen).

    arrays: uv (P,2) points of all domains; maxh (P,) local size at each point; pt_off (D+1,)
    offsets of each domain's points; seg (S,2) segments in domain-local point indices, domain
    on the left; seg_off (D+1,); dom_maxh (D,) largest size per domain.
    params: {"grading": float, "optsteps": int}.
    Returns out_uv (Q,2), out_pt_off (D+1,), out_tri (T,3) domain-local, out_tri_off (D+1,) and
    info {"failed": [[domain, message], ...]}.
    """
    import netgen.meshing as nm
    from netgen.geom2d import SplineGeometry

    from cityseam.core.child import report_progress

    nm.SetMessageImportance(0)
    uv, maxh = arrays["uv"], arrays["maxh"]
    pt_off, seg, seg_off, dom_maxh = arrays["pt_off"], arrays["seg"], arrays["seg_off"], arrays["dom_maxh"]
    grading = float(params["grading"])
    optsteps = int(params.get("optsteps", 3))
    n_dom = len(pt_off) - 1
    out_uv, out_tri, out_pt_off, out_tri_off, failed = [], [], [0], [0], []
    for d in range(n_dom):
        if d % 200 == 0:
            report_progress(d / max(n_dom, 1), f"meshing {n_dom} domains")
        p = uv[pt_off[d]:pt_off[d + 1]]
        h = maxh[pt_off[d]:pt_off[d + 1]]
        s = seg[seg_off[d]:seg_off[d + 1]]
        try:
            geo = SplineGeometry()
            ids = [geo.AppendPoint(float(x), float(y), maxh=float(hh)) for (x, y), hh in zip(p, h)]
            for a, b in s:
                geo.Append(["line", ids[a], ids[b]], leftdomain=1, rightdomain=0)
            mesh = geo.GenerateMesh(maxh=float(dom_maxh[d]), grading=grading, optsteps2d=optsteps)
            q = np.array([pt.p for pt in mesh.Points()], dtype=float)[:, :2]
            t = np.array([[v.nr for v in el.vertices] for el in mesh.Elements2D()], dtype=np.int64) - 1
            if t.size == 0:
                raise RuntimeError("no triangles")
        except Exception as exc:  # Netgen raises its own exception types
            failed.append([d, str(exc)[:200]])
            q = np.zeros((0, 2))
            t = np.zeros((0, 3), dtype=np.int64)
        out_uv.append(q)
        out_tri.append(t.reshape(-1, 3))
        out_pt_off.append(out_pt_off[-1] + len(q))
        out_tri_off.append(out_tri_off[-1] + len(t))
    report_progress(1.0, "meshed")
    return {
        "out_uv": np.concatenate(out_uv) if out_uv else np.zeros((0, 2)),
        "out_pt_off": np.array(out_pt_off, dtype=np.int64),
        "out_tri": np.concatenate(out_tri) if out_tri else np.zeros((0, 3), dtype=np.int64),
        "out_tri_off": np.array(out_tri_off, dtype=np.int64),
        "info": {"failed": failed},
    }


def tri2d_name() -> str:
    from cityseam.mesh2d import tri2d

    return tri2d.name()


@dataclass(slots=True)
class Domain:
    """A 2D domain: the terrain (xy) or one planar building face (its own u,v basis)."""

    kind: str  # "terrain" | "face"
    patch: int
    loops: list  # list of loops; a loop is a list of (curve index, forward: bool)
    origin: np.ndarray = None  # (3,) point of the plane (faces)
    u: np.ndarray = None
    v: np.ndarray = None
    normal: np.ndarray = None
    maxh: float = 50.0
    result: tuple = None  # (uv (q,2), tri (t,3), gid (q,) global ids or -1); see result_of
    exact: bool = False  # its mesh holds every point its curves had when it was meshed (harvest)
    pack: tuple = None  # (Pack, k): its exact mesh is the k-th of a pack's, and result is None


class Pack:
    """The exact meshes (each beginning with its input points, unchanged) of one mesher call's
    domains, kept in the mesher's arrays: domain doms[k]'s points are uv[p_off[k]:p_off[k + 1]], its
    triangles tri[t_off[k]:t_off[k + 1]] (local indices), the global ids of its input points
    gids[g_off[k]:g_off[k + 1]]; ids (after harvest) the global id of every point (-1: inner).
    Boston's 185,000 faces are assembled from these arrays, not from 185,000 tuples of slices."""

    __slots__ = ("doms", "uv", "tri", "p_off", "t_off", "gids", "g_off", "ids")

    def __init__(self, doms, uv, tri, p_off, t_off, gids, g_off):
        self.doms, self.uv, self.tri, self.gids = np.asarray(doms, dtype=np.int64), uv, tri, gids
        self.p_off, self.t_off = np.asarray(p_off, dtype=np.int64), np.asarray(t_off, dtype=np.int64)
        self.g_off = None if g_off is None else np.asarray(g_off, dtype=np.int64)
        self.ids = None

    def set_ids(self, ks: np.ndarray) -> None:
        """The ids of the points of meshes ks: their input points' global ids, then -1."""
        if self.ids is None:
            self.ids = np.full(len(self.uv), -1, dtype=np.int64)
        n_in = self.g_off[ks + 1] - self.g_off[ks]
        self.ids[runs(self.p_off[ks], n_in)] = self.gids[runs(self.g_off[ks], n_in)]

    def result(self, k: int) -> tuple:
        """Mesh k as a domain's result (uv, tri, gid): views of the pack's arrays."""
        a, b = int(self.p_off[k]), int(self.p_off[k + 1])
        return self.uv[a:b], self.tri[int(self.t_off[k]):int(self.t_off[k + 1])], self.ids[a:b]


def result_of(dom: Domain) -> tuple:
    """The domain's mesh (uv, tri, gid), taken out of its pack when it is in one."""
    if dom.result is None and dom.pack is not None:
        dom.result = dom.pack[0].result(dom.pack[1])
        dom.pack = None
    return dom.result


def face_table(doms: list, attr: str) -> np.ndarray:
    """(len(doms), 3): each face domain's origin, u, v or normal (attr), zeros for the terrain. One
    concatenate with a dtype: several times faster than np.array of 185,000 rows (Boston)."""
    zero = np.zeros(3)
    return np.concatenate([getattr(dom, attr) if dom.kind == "face" else zero for dom in doms] + [np.zeros(0)],
                          dtype=float).reshape(-1, 3)


def curves_of(dom: Domain) -> list:
    """The curves of a domain's loops, in loop order."""
    return [ci for loop in dom.loops for ci, _ in loop]


def project(doms: list, gids: np.ndarray, pt_off: np.ndarray, X: np.ndarray, frames=None,
             engine: str = "auto") -> np.ndarray:
    """The points X[gids] (N,3), domain k's at [pt_off[k], pt_off[k + 1]), in the 2D coordinates of
    their domains doms[k] -> (N,2): the terrain's x, y; a face's (p - origin) . u, . v (row_dots).
    frames: (origin, u, v), each (len(doms),3), when the caller has them (else from doms).
    engine: "auto" (compiled, cityseam.native, when it is built), "native" or "python"."""
    dom_of = np.repeat(np.arange(len(doms)), np.diff(pt_off))
    face = np.array([dom.kind == "face" for dom in doms], dtype=bool)
    if not face.any():
        return X[gids, :2].copy()
    o, u, v = frames if frames is not None else (face_table(doms, a) for a in ("origin", "u", "v"))
    if engine == "native" or (engine == "auto" and native.available()):
        return native.project(X, gids, np.where(face[dom_of], dom_of, -1), o, u, v)
    P = X[gids]
    out = P[:, :2].copy()
    on = face[dom_of]
    k = dom_of[on]
    d = P[on] - o[k]
    out[on] = np.stack([row_dots(d, u[k]), row_dots(d, v[k])], axis=1)
    return out


def _domain_inputs(domains, todo, curves):
    """The boundaries of the domains todo, all at once, concatenated: (global ids (N,), domain k's
    at [pt_off[k], pt_off[k + 1]) in the order its loops first reach them; segments (S,2) in those
    local indices, domain k's at [seg_off[k], seg_off[k + 1]); segment owners (S,3): curve,
    forward (0/1), piece j along the loop's direction) = (gids, pt_off, segs, seg_off, owner)."""
    # (np.fromiter and flat iterators: half a million curves and a million loop entries on Boston,
    # where lists of tuples made into arrays took twice as long)
    # every (domain, curve, direction) of the loops
    loops = [domains[d].loops for d in todo]
    n_refs = np.fromiter((sum(map(len, ls)) for ls in loops), dtype=np.int64, count=len(loops))
    flat = chain.from_iterable  # domains -> loops -> (curve, forward) -> numbers
    ci, fwd = np.fromiter(flat(flat(flat(loops))), dtype=np.int64, count=2 * int(n_refs.sum())).reshape(-1, 2).T
    dom = np.repeat(np.arange(len(loops), dtype=np.int64), n_refs)
    # the chains (a, its points, b) of the curves they use (the terrain alone: a fraction of them),
    # numbered as ci then is
    cg = ci  # the curves' own numbers, for the owners
    sel = np.arange(len(curves))  # the curves used (all, or the fraction used)
    if 2 * len(ci) < len(curves):
        sel, ci = np.unique(ci, return_inverse=True)
    a, b = curve_ends(curves, sel)
    n_ids, inner_gids = inner_ids(curves, sel)
    size = n_ids + 2  # every curve's chain: a, its points, b
    start = np.cumsum(size) - size
    ids_chain = np.zeros(int(size.sum()), dtype=np.int64)
    inner = np.ones(len(ids_chain), dtype=bool)
    inner[start] = inner[start + size - 1] = False
    ids_chain[start] = a
    ids_chain[start + size - 1] = b
    ids_chain[inner] = inner_gids
    L = size[ci]
    step = np.arange(int(L.sum())) - np.repeat(np.cumsum(L) - L, L)
    pos = np.repeat(start[ci], L) + np.where(np.repeat(fwd, L) == 1, step, np.repeat(L - 1, L) - step)
    g, g_dom = ids_chain[pos], np.repeat(dom, L)
    # local ids: first appearance within the domain
    n = int(ids_chain.max()) + 1 if len(ids_chain) else 1
    if native.available():
        local, gids, dom_start = native.first_ids(g, np.searchsorted(g_dom, np.arange(len(todo) + 1)), n)
    else:
        key, first, inv = np.unique(g_dom * n + g, return_index=True, return_inverse=True)
        order = np.argsort(first)
        rank = np.zeros(len(key), dtype=np.int64)
        rank[order] = np.arange(len(key))
        dom_start = np.searchsorted(key // n, np.arange(len(todo) + 1))
        local = rank[inv.reshape(-1)] - dom_start[g_dom]
        gids = (key % n)[order]
    # the pieces between consecutive chain points
    # (every chain entry but each chain's last starts one; their owners repeat per chain)
    seg = np.flatnonzero(step < np.repeat(L - 1, L))
    segs = np.empty((len(seg), 2), dtype=np.int64)
    segs[:, 0], segs[:, 1] = local[seg], local[seg + 1]
    owner = np.empty((len(seg), 3), dtype=np.int64)
    owner[:, 0], owner[:, 1], owner[:, 2] = np.repeat(cg, L - 1), np.repeat(fwd, L - 1), step[seg]
    seg_start = np.searchsorted(np.repeat(dom, L - 1), np.arange(len(todo) + 1))
    return gids, dom_start, segs, seg_start, owner


def choose_triangulator(cfg_terrain: dict, notes: list) -> str:
    """[terrain] triangulator: "cdt" (the default; "netgen" when the pythoncdt package is missing)
    or "netgen", with a note when a slower mesher runs; CitySeamError for any other value."""
    triangulator = str(cfg_terrain.get("triangulator", "cdt"))
    if triangulator == "cdt":
        from cityseam.mesh2d import tri2d
        if not tri2d.available():
            notes.append("the pythoncdt package is missing: Netgen meshes the surface (slower)")
            triangulator = "netgen"
        elif not tri2d.native.available():
            notes.append("the compiled mesher is not built (make native): the numpy mesher ran (slower)")
    if triangulator not in ("cdt", "netgen"):
        raise CitySeamError(f"[terrain] triangulator = {triangulator!r}: allowed are 'cdt' and 'netgen'")
    return triangulator


def mesh_domains(domains, todo, curves, X, size, h_known, grading, optsteps, ground, progress, cancel, stats, notes,
                 triangulator="cdt", before_faces=None, points=None, tables=None, patch_names=None):
    """Mesh the domains ``todo``: all at once with cityseam.mesh2d.tri2d ("cdt", in this process), or with
    Netgen in two child processes (terrain | faces); domains the CDT rejects go to Netgen. h_known:
    the size field at X's first points (only the points added since are sized here).
    before_faces: called once the terrain's mesh has started (cdt) and before the faces' inputs
    are prepared (it may add points to ``points``, the Points X came from: the faces' curves, and
    returns their sizes). tables: the domains' frames ("origin", "u", "v": (D,3) each, a row per
    domain), when the caller has them. patch_names: the patches' names (the notes name the building
    of a face). Sets each domain's result (see :class:`Domain`)."""
    inputs = _MesherInputs(domains, curves, X, size, h_known, triangulator, before_faces, points, tables)
    results = []  # (group, out arrays, {local index: failure message})
    given = []  # the mesher's input arrays of each CDT part
    netgen_todo = list(todo)
    if triangulator == "cdt" and todo:
        results, given, netgen_todo = _mesh_cdt(inputs, todo, grading, progress, cancel, notes, patch_names)
    n_cdt = len(results)
    if triangulator != "cdt":
        inputs.faces_ready()
        if todo:
            inputs.prepare(todo)
    results += _mesh_netgen(inputs, netgen_todo, grading, optsteps, progress, cancel)
    redo = set(netgen_todo) if triangulator == "cdt" else set()
    _keep_results(inputs, results, given, n_cdt, redo, stats, notes, patch_names)


class _MesherInputs:
    """The domains' mesher inputs, made group by group (each domain's the same whichever domains
    are prepared with it) and kept for the results: the points X and their sizes h_all, extended
    by before_faces (see :func:`mesh_domains`) when the faces are prepared."""

    def __init__(self, domains, curves, X, size, h_known, triangulator, before_faces, points, tables):
        self.domains, self.curves, self.size, self.triangulator = domains, curves, size, triangulator
        self.before_faces, self.points, self.tables = before_faces, points, tables
        known = h_known[:len(X)]
        self.X = X
        self.h_all = np.concatenate([known, size(X[len(known):])])
        self.inputs = {}

    def faces_ready(self) -> None:
        """Call before_faces (once) and size the points it added."""
        if self.before_faces is None:
            return
        h_new = self.before_faces()
        self.before_faces = None
        self.X = self.points.array()
        self.h_all = np.concatenate([self.h_all, h_new])
        # nothing left, unless added elsewhere
        self.h_all = np.concatenate([self.h_all, self.size(self.X[len(self.h_all):])])

    def prepare(self, group) -> dict:
        """Each domain's mesher input (the same whichever domains are prepared with it), kept in
        ``inputs``; returns the mesher's arrays of the group (arrays_of(group), without copies)."""
        domains, size, X, h_all = self.domains, self.size, self.X, self.h_all
        gids, pt_off, segs, seg_off, owner = _domain_inputs(domains, group, self.curves)
        doms = [domains[d] for d in group]
        frames = None if self.tables is None else tuple(self.tables[a][group] for a in ("origin", "u", "v"))
        uv = project(doms, gids, pt_off, X, frames)
        # local size: the size field (and for Netgen never below 1.25 x the adjacent boundary pieces)
        at = pt_off[:-1]
        h = h_all[gids]
        if self.triangulator == "netgen":  # Netgen splits boundary pieces longer than its local size
            seg_dom = np.repeat(np.arange(len(group)), np.diff(seg_off))
            a, b = segs[:, 0] + at[seg_dom], segs[:, 1] + at[seg_dom]
            seglen = np.linalg.norm(uv[a] - uv[b], axis=1)
            adj = np.zeros(len(gids))
            np.maximum.at(adj, a, seglen)
            np.maximum.at(adj, b, seglen)
            h = np.maximum(h, 1.25 * adj)
        h_max = np.maximum.reduceat(h, at)
        span = np.max(np.maximum.reduceat(uv, at) - np.minimum.reduceat(uv, at), axis=1)
        face = np.array([dom.kind == "face" for dom in doms], dtype=bool)
        dmax = np.where(face, np.minimum(size.hmax, np.minimum(np.maximum(h_max, 1e-3), np.maximum(span, 1e-3))),
                        size.hmax).astype(float)
        # each domain's rows are sliced from the group's arrays when needed (input_of): np.split
        # into 185,000 pieces per array (Boston) cost more than the slicing of the results loop
        part = (gids, segs, owner, uv, h, dmax, pt_off.tolist(), seg_off.tolist())
        self.inputs.update(zip(group, zip(repeat(part), range(len(group)))))
        return {"uv": uv, "maxh": h, "pt_off": pt_off.astype(np.int64), "seg": segs,
                "seg_off": seg_off.astype(np.int64), "dom_maxh": dmax}

    def input_of(self, d) -> tuple:
        """(global ids, segments, owners, uv, sizes, largest size) of domain d."""
        (gids, segs, owner, uv, h, dmax, po, so), k = self.inputs[d]
        a, b, sa, sb = po[k], po[k + 1], so[k], so[k + 1]
        return gids[a:b], segs[sa:sb], owner[sa:sb], uv[a:b], h[a:b], float(dmax[k])

    def arrays_of(self, group) -> dict:
        """The mesher's arrays of domains prepared (in any groups)."""
        rows = [self.input_of(d) for d in group]
        return {"uv": np.concatenate([r[3] for r in rows]),
                "maxh": np.concatenate([r[4] for r in rows]),
                "pt_off": np.cumsum([0] + [len(r[3]) for r in rows]).astype(np.int64),
                "seg": np.concatenate([r[1] for r in rows]),
                "seg_off": np.cumsum([0] + [len(r[1]) for r in rows]).astype(np.int64),
                "dom_maxh": np.array([r[5] for r in rows], dtype=float)}


def _mesh_cdt(inputs: _MesherInputs, todo, grading, progress, cancel, notes, patch_names=None
              ) -> tuple[list, list, list]:
    """The domains todo meshed with cityseam.mesh2d.tri2d: (results (group, out arrays, {}) per
    part, the mesher's input arrays per part, the domains it rejected, for Netgen)."""
    from cityseam.mesh2d import tri2d

    domains = inputs.domains
    results = []
    progress(f"meshing {len(todo)} domains (CDT)", 0.0)
    # the terrain and the faces in two threads (the compiled mesher, the CDT and numpy release
    # the GIL): the terrain is meshed while the faces' inputs are prepared
    parts = [[d for d in todo if domains[d].kind == "terrain"], [d for d in todo if domains[d].kind == "face"]]
    parts = [g for g in parts if g]
    given = []  # the mesher's input arrays of each part
    with ThreadPoolExecutor(max_workers=len(parts)) as ex:
        jobs = []
        for g in parts:
            if domains[g[0]].kind == "face":
                inputs.faces_ready()
            given.append(inputs.prepare(g))
            jobs.append(ex.submit(tri2d.mesh_domains_job, given[-1], {"grading": grading}))
        outs = [j.result() for j in jobs]
    netgen_todo = []
    for group, out in zip(parts, outs):
        info = out.pop("info")
        rejected = {int(k): msg for k, msg in info.get("failed", [])}
        results.append((group, out, {}))
        netgen_todo += [group[k] for k in sorted(rejected)]
        for k in sorted(rejected):
            notes.append(f"{domain_name(domains[group[k]], patch_names)}: the CDT rejected it ({rejected[k]}); "
                         f"meshed with Netgen instead")
    if cancel is not None and cancel.cancelled:
        raise Cancelled("cancelled by the user")
    return results, given, netgen_todo


NETGEN_JOB = "cityseam.surface.meshing:mesh_domains_job"
# the Netgen child's time limit: a base plus a time per expected triangle (Netgen makes thousands of
# triangles a second; a loop that runs back over itself can keep it busy without end)
NETGEN_BASE_S = 30.0
NETGEN_S_PER_TRIANGLE = 1e-3


def netgen_timeout(arrays: dict) -> float:
    """The time limit (s) of one Netgen child meshing the domains of ``arrays`` (the mesher's input
    arrays, see :func:`mesh_domains_job`): NETGEN_BASE_S plus NETGEN_S_PER_TRIANGLE per triangle
    expected, each domain's area (m^2, from its boundary segments) over the square of its mean local
    size, and per boundary point."""
    uv, seg, pt_off, seg_off, maxh = arrays["uv"], arrays["seg"], arrays["pt_off"], arrays["seg_off"], arrays["maxh"]
    n_dom = len(pt_off) - 1
    if n_dom <= 0 or not len(seg):
        return NETGEN_BASE_S
    seg_dom = np.repeat(np.arange(n_dom), np.diff(seg_off))
    a, b = uv[seg[:, 0] + pt_off[seg_dom]], uv[seg[:, 1] + pt_off[seg_dom]]
    area = np.abs(np.bincount(seg_dom, a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0], minlength=n_dom)) / 2
    n_pt = np.diff(pt_off)
    h = np.bincount(np.repeat(np.arange(n_dom), n_pt), maxh, minlength=n_dom) / np.maximum(n_pt, 1)
    expected = float(np.sum(2.5 * area / np.maximum(h, 1e-6) ** 2) + len(uv))
    return NETGEN_BASE_S + NETGEN_S_PER_TRIANGLE * expected


def _mesh_netgen(inputs: _MesherInputs, netgen_todo, grading, optsteps, progress, cancel) -> list:
    """The domains netgen_todo (prepared) meshed by Netgen in two child processes, terrain | faces:
    [(group, out arrays, {local index: failure message})]. Each child has a time limit
    (:func:`netgen_timeout`); when it runs out or the child fails, every face of its group is a
    failure (ear clipping follows, :func:`_keep_results`) and the terrain a CitySeamError."""
    domains = inputs.domains
    groups = [[d for d in netgen_todo if domains[d].kind == "terrain"],
              [d for d in netgen_todo if domains[d].kind == "face"]]
    groups = [g for g in groups if g]

    def run(group):
        from cityseam.core.child import run_in_child

        terrain = domains[group[0]].kind == "terrain"
        frac_name = "terrain" if terrain else f"{len(group)} building faces"
        arrays = inputs.arrays_of(group)
        timeout = netgen_timeout(arrays)
        try:
            out, info = run_in_child(NETGEN_JOB, arrays, {"grading": grading, "optsteps": optsteps},
                                     progress=lambda m, f: progress(f"meshing {frac_name}", f), cancel=cancel,
                                     timeout=timeout)
        except CitySeamError as exc:
            first = str(exc).splitlines()[0][:200]
            if terrain:
                raise CitySeamError(f"terrain meshing failed (Netgen): {first}") from None
            n = len(group)
            empty = {"out_uv": np.zeros((0, 2)), "out_pt_off": np.zeros(n + 1, dtype=np.int64),
                     "out_tri": np.zeros((0, 3), dtype=np.int64), "out_tri_off": np.zeros(n + 1, dtype=np.int64)}
            return group, empty, {k: first for k in range(n)}
        return group, out, {int(d): msg for d, msg in info.get("failed", [])}

    if not groups:
        return []
    with ThreadPoolExecutor(max_workers=len(groups)) as ex:
        return list(ex.map(run, groups))


def _keep_results(inputs: _MesherInputs, results, given, n_cdt, redo, stats, notes, patch_names=None) -> None:
    """Each meshed domain's result: the CDT's exact meshes (the first n_cdt results, their input
    points first, unchanged) kept in a :class:`Pack`, the others as (uv, tri, exact, gids, segs,
    owner, uv_in) for :func:`cityseam.surface.assembling.harvest`; Netgen's failures (ear clipping for
    a face, CitySeamError for the terrain). redo: the domains the CDT rejected (Netgen's result
    follows)."""
    domains = inputs.domains
    for r, (group, out, failed) in enumerate(results):
        # (the offsets as lists, the arrays in locals: this loop runs once per domain, 185,000 on Boston)
        same = _same_first_points(out, given[r]).tolist() if r < n_cdt else None
        out_uv, out_tri = out["out_uv"], out["out_tri"]
        p_off, t_off = out["out_pt_off"].tolist(), out["out_tri_off"].tolist()
        skip = redo if r < n_cdt else ()
        pack = None
        if r < n_cdt:  # the CDT's exact meshes stay in its arrays (the group's inputs: one part)
            part = inputs.inputs[group[0]][0]
            pack = Pack(group, out_uv, out_tri, out["out_pt_off"], out["out_tri_off"], part[0], part[6])
        for k, d in enumerate(group):
            if d in skip:
                continue  # the CDT rejected it; Netgen's result follows
            dom = domains[d]
            if pack is not None and same[k]:
                # the CDT returns the input points first, unchanged, and never splits a boundary
                # segment (tri2d raises if a point falls on one): no point to look up
                dom.result, dom.pack = None, (pack, k)
                continue
            dom.pack = None
            gids, segs, owner, uv_in, _, _ = inputs.input_of(d)
            uv = out_uv[p_off[k]:p_off[k + 1]]
            tri = out_tri[t_off[k]:t_off[k + 1]]
            if failed and k in failed:
                if dom.kind == "terrain":
                    raise CitySeamError(f"terrain meshing failed (Netgen): {failed[k]}")
                # fallback: ear clipping of the boundary points (watertight, lower quality)
                uv, tri = _earcut(uv_in, segs, dom)
                stats["fallback_faces"] += 1
                notes.append(f"{domain_name(dom, patch_names)}: Netgen failed ({failed[k]}); ear clipping used")
                exact = len(uv) >= len(uv_in) and np.array_equal(uv[:len(uv_in)], uv_in)
            else:
                exact = False  # matched by position (harvest)
            dom.result = (uv, tri, exact, gids, segs, owner, uv_in)


def domain_name(dom: Domain, patch_names=None) -> str:
    """A domain as the notes name it: "the terrain", or "face of <building patch> at (x, y, z)
    normal (nx, ny, nz)" (its plane's origin, local frame, m)."""
    if dom.kind == "terrain":
        return "the terrain"
    name = patch_names[dom.patch] if patch_names is not None and dom.patch < len(patch_names) else f"patch {dom.patch}"
    o = ", ".join(f"{c:.3f}" for c in np.asarray(dom.origin, float))
    n = ", ".join(f"{c:.2f}" for c in np.asarray(dom.normal, float)) if dom.normal is not None else "?"
    return f"face of {name} at ({o}) normal ({n})"


def _same_first_points(out: dict, given: dict) -> np.ndarray:
    """Per domain of a mesher's output (bool): its points start with the domain's input points (the
    mesher's input arrays ``given``: uv, pt_off)."""
    n_in = np.diff(given["pt_off"])
    off = out["out_pt_off"]
    ok = np.diff(off) >= n_in
    pos = runs(off[:-1], n_in)
    if not len(pos) or not len(out["out_uv"]):
        return ok
    differ = np.any(out["out_uv"][np.minimum(pos, len(out["out_uv"]) - 1)] != given["uv"], axis=1)
    return ok & (np.bincount(np.repeat(np.arange(len(n_in)), n_in), differ, minlength=len(n_in)) == 0)


def _earcut(uv_in, segs, dom):
    """Ear-clipping triangulation of a domain's boundary loops (k,2) -> (uv, tri)."""
    import mapbox_earcut as earcut

    nxt = dict(zip(segs[:, 0].tolist(), segs[:, 1].tolist()))
    seen, loops = set(), []
    for s in segs[:, 0]:
        if s in seen:
            continue
        loop, cur = [], int(s)
        while cur not in seen:
            seen.add(cur)
            loop.append(cur)
            cur = nxt[cur]
        loops.append(loop)
    from cityseam.core.geometry import ring_area
    loops.sort(key=lambda lp: -abs(ring_area(uv_in[lp])))
    idx = np.concatenate([np.array(lp) for lp in loops])
    ends = np.cumsum([len(lp) for lp in loops]).astype(np.uint32)
    tri = np.asarray(earcut.triangulate_float64(uv_in[idx], ends), dtype=np.int64).reshape(-1, 3)
    return uv_in.copy(), idx[tri]
