"""The walk union engine ("walk"): the method's exact external-boundary walk, no OpenCASCADE.

:class:`WalkEngine` unites one cluster through :func:`cityseam.union.walk3d.unite_prisms` and
returns a :class:`~cityseam.core.model.Building` with polyhedra (closed, outward, 2-manifold shells
with coplanar faces merged), the exact volume, the boundary area, ground outlines and notes.
:meth:`WalkEngine.unite_clusters` does many clusters in one walk (one arrangement for all: the
fast path for whole cities) and gives the same Buildings.

Options: ``non_manifold`` = "bridge" (default: each place where parts touch only along an edge or
at a vertex is closed by a bridge prism ``bridge_width`` m wide, at least 20 grid steps, noted with
the parts it joins) or "separate" (such parts stay separate shells: an exact union, but a surface
that shares only points there, which no volume mesher accepts).
``shape`` = True also builds an OpenCASCADE Part.Solid / Part.Compound (Building.shape).
A cluster the walk cannot do raises :class:`~cityseam.union.UnionFailed` (the runner falls back).

General polyhedra (sloped faces, imported closed meshes): :meth:`WalkEngine.unite_polyhedra_cluster`
sends a cluster whose polyhedra are all vertical prisms to walk3d (the fast path) and any other to
:func:`cityseam.union.walk3d_general.unite_polyhedra` (no footprint input path makes them yet).
"""
from __future__ import annotations

import numpy as np

from cityseam.core.model import Building, CitySeamError, Cluster
from cityseam.core.tolerances import Tolerances

from . import UnionFailed
from .walk2d import WalkError
from .walk3d import GridPrism, PrismUnion, grid_prisms, unite_prisms
from .walk3d_general import as_grid_prism, unite_polyhedra_detail

__all__ = ["WalkEngine", "walk_solid"]

NON_MANIFOLD = ("separate", "bridge")


def _check_options(options: dict) -> str:
    nm = (options or {}).get("non_manifold", "bridge")
    if nm not in NON_MANIFOLD:
        raise UnionFailed(f"non_manifold = {nm!r}: allowed {NON_MANIFOLD}")
    return nm


def _width(options: dict):
    """options["bridge_width"] (m) or None (the least width, see walk3d.bridge_steps)."""
    w = (options or {}).get("bridge_width")
    return None if w is None else float(w)


def walk_solid(poly):
    """A valid Part.Solid from a walk polyhedron (shared vertices and edges, as STEP wants).

    cityseam.union.solids.polyhedron_to_solid (which also repairs faces whose hole wires OCC takes the
    wrong way round); raises UnionFailed when no valid solid results.
    """
    from .solids import polyhedron_to_solid

    try:
        return polyhedron_to_solid(poly)
    except CitySeamError as exc:
        raise UnionFailed(f"the walk's shell does not give a valid OpenCASCADE solid: {exc}") from exc


def _shape(polyhedra):
    from cityseam.core.occ import part

    solids = [walk_solid(p) for p in polyhedra]
    return solids[0] if len(solids) == 1 else part().Compound(solids)


def _building(cid: str, cluster: Cluster, res: PrismUnion, options: dict, tol: Tolerances,
              members=None) -> Building:
    if not res.polyhedra:
        raise UnionFailed(f"cluster {cid}: the walk found no solid (every part has zero area or height)")
    members = [fp.key for fp in cluster.footprints] if members is None else members
    b = Building(bid=cid, members=members, polyhedra=res.polyhedra,
                 volume=res.volume, area=res.area, engine="walk", bottom_outlines=res.bottom_outlines,
                 notes=list(res.notes))
    if getattr(res, "rounded", 0):
        b.notes.append(f"{res.rounded} crossing point(s) of part outlines snap-rounded to the {tol.precision} m grid")
    if options.get("shape"):
        try:
            b.shape = _shape(res.polyhedra)
        except Exception as exc:  # OCC refuses the B-rep: the arrays are still right
            b.notes.append(f"no OpenCASCADE solid: {exc}")
    return b


class WalkEngine:
    """Unite clusters with the exact boundary walk (see the module docstring)."""

    name = "walk"

    def unite_cluster(self, cluster: Cluster, tol: Tolerances, options: dict) -> Building:
        """The union of ``cluster`` (Building.engine = "walk"). Raises UnionFailed."""
        return self.unite_cluster_detail(cluster, tol, options)[0]

    def unite_cluster_detail(self, cluster: Cluster, tol: Tolerances, options: dict):
        """(Building, the walk's PrismUnion with its counters, e.g. .rounded). Raises UnionFailed."""
        options = options or {}
        nm = _check_options(options)
        if not cluster.footprints:
            raise UnionFailed(f"cluster {cluster.cid} is empty")
        try:
            res = unite_prisms(grid_prisms(cluster.footprints, tol), tol, non_manifold=nm,
                               bridge_width=_width(options), names=[fp.key for fp in cluster.footprints])
        except WalkError as exc:
            raise UnionFailed(f"cluster {cluster.cid}: walk failed: {exc}") from exc
        return _building(cluster.cid, cluster, res, options, tol), res

    def unite_clusters(self, clusters: list[Cluster], tol: Tolerances, options: dict) -> list:
        """Unite many clusters in one walk; returns per cluster a Building or the UnionFailed raised.

        Clusters must not touch each other (cluster_footprints guarantees it). When the joint walk
        fails, each cluster is walked alone so that only the bad one fails.
        """
        options = options or {}
        nm = _check_options(options)
        prisms: list[GridPrism] = []
        owner: list[int] = []
        names: list = []
        for ci, cl in enumerate(clusters):
            try:
                gp = grid_prisms(cl.footprints, tol)
            except WalkError:
                gp = []
            prisms += gp
            owner += [ci] * len(gp)
            names += [fp.key for fp in cl.footprints][:len(gp)]
        try:
            res = unite_prisms(prisms, tol, non_manifold=nm, bridge_width=_width(options), names=names)
        except WalkError:
            out = []
            for cl in clusters:
                try:
                    out.append(self.unite_cluster(cl, tol, options))
                except UnionFailed as exc:
                    out.append(exc)
            return out
        owner_a = np.asarray(owner, np.int64)
        per: list[list[int]] = [[] for _ in clusters]
        for s, labs in enumerate(res.shell_labels):
            cs = set(owner_a[labs].tolist()) if labs else set()
            if len(cs) != 1:
                return [self._alone(cl, tol, options) for cl in clusters]
            per[cs.pop()].append(s)
        attributed = {n for sn in res.shell_notes for n in sn}
        if any(n not in attributed for n in res.notes):
            # a note no shell owns (a part without height, a void or bridge not placed on a shell):
            # walk each cluster alone so that every note lands on its building
            return [self._alone(cl, tol, options) for cl in clusters]
        rl = res.rounded_labels if res.rounded_labels is not None else np.zeros(0, np.int64)
        rounded = np.bincount(owner_a[rl[rl < len(owner_a)]], minlength=len(clusters))
        out = []
        for ci, cl in enumerate(clusters):
            shells = per[ci]
            if not shells:
                out.append(self._alone(cl, tol, options))
                continue
            polys = [res.polyhedra[s] for s in shells]
            sub = PrismUnion(polys, [res.shell_labels[s] for s in shells],
                             sum(res.shell_volumes[s] for s in shells), sum(res.shell_areas[s] for s in shells),
                             [lp for s in shells for lp in res.shell_outlines[s]],
                             [n for s in shells for n in res.shell_notes[s]], rounded=int(rounded[ci]))
            try:
                out.append(_building(cl.cid, cl, sub, options, tol))
            except UnionFailed as exc:
                out.append(exc)
        return out

    def unite_polyhedra_cluster(self, cid: str, polys: list, tol: Tolerances, options: dict) -> Building:
        """The union of closed planar-faced polyhedra (list of Polyhedron, metres) as a Building.

        All vertical prisms: walk3d (exact, fast); otherwise the general walk. options as
        unite_cluster, plus "members" (names of the polyhedra, default their indices) and
        "max_steps" (the general walk's step bound). Raises UnionFailed.
        """
        options = options or {}
        nm = _check_options(options)
        if not polys:
            raise UnionFailed(f"cluster {cid} is empty")
        members = list(options.get("members") or [str(k) for k in range(len(polys))])
        prisms = [as_grid_prism(p, tol) for p in polys]
        try:
            if all(pr is not None for pr in prisms):
                res = unite_prisms(prisms, tol, non_manifold=nm, bridge_width=_width(options), names=members)
            else:
                res = unite_polyhedra_detail(polys, tol, nm, options.get("max_steps"), _width(options))
        except WalkError as exc:
            raise UnionFailed(f"cluster {cid}: walk failed: {exc}") from exc
        except UnionFailed as exc:
            raise UnionFailed(f"cluster {cid}: walk failed: {exc}") from exc
        return _building(cid, Cluster(cid, []), res, options, tol, members)

    def _alone(self, cl, tol, options):
        try:
            return self.unite_cluster(cl, tol, options)
        except UnionFailed as exc:
            return exc
