"""The OpenCASCADE union engine ("occ"): multiFuse of a cluster's prisms.

A singleton cluster passes through untouched (its prism, as arrays and as a Part.Solid). A larger
cluster is fused with ``multiFuse`` and the fuzzy value ``tol.fuzzy``, coplanar faces are merged
with ``removeSplitter`` (ShapeUpgrade_UnifySameDomain), and the result must be a valid shape of
solids whose boundary, read back as polyhedra, is watertight and has the same volume; otherwise
:class:`~cityseam.union.UnionFailed` is raised and the runner keeps the members as separate solids.

Behaviour on degenerate contact, as OpenCASCADE 7.6 gives it (asserted in tests/test_union_occ.py):
prisms that meet only along an edge or at a vertex stay separate solids of one compound
(non_manifold = "separate"); "bridge" is not available with this engine and is noted.
Enclosed voids (a roofed-over courtyard) are filled: only the outer shell of each solid is kept,
as the walk engine does.
"""
from __future__ import annotations

from cityseam.core.geometry import is_watertight, signed_volume
from cityseam.core.model import Building, CitySeamError, Cluster
from cityseam.core.tolerances import Tolerances

from . import UnionFailed
from .solids import (
    ground_outlines,
    polyhedron_triangles,
    prism,
    prism_area,
    prism_ground_outlines,
    prism_solid,
    prism_volume,
    shape_to_polyhedra,
)

__all__ = ["OccEngine", "GROUND_Z"]

GROUND_Z = 0.0
"""z (m) of the ground reference in the building frame: a footprint's base is measured from it."""


class OccEngine:
    """Unite each cluster with OpenCASCADE's general fuse (see the module docstring)."""

    name = "occ"

    def unite_cluster(self, cluster: Cluster, tol: Tolerances, options: dict) -> Building:
        """The union of ``cluster`` as a Building with .shape set (a Part.Solid or Part.Compound).

        Raises UnionFailed when OCC cannot fuse the cluster or its result is invalid.
        """
        options = options or {}
        members = [fp.key for fp in cluster.footprints]
        if not cluster.footprints:
            raise UnionFailed(f"cluster {cluster.cid} is empty")
        if len(cluster.footprints) == 1:
            return self._singleton(cluster, tol)
        try:
            solids = [prism_solid(fp) for fp in cluster.footprints]
        except CitySeamError as exc:
            raise UnionFailed(f"cluster {cluster.cid}: {exc}") from exc
        notes: list[str] = []
        try:
            fused = solids[0].multiFuse(solids[1:], float(tol.fuzzy))
            fused = fused.removeSplitter()
        except Exception as exc:  # Part.OCCError and friends
            raise UnionFailed(f"cluster {cluster.cid}: OpenCASCADE multiFuse failed: {exc}") from exc
        shape = self._outer_solids(fused, cluster.cid, notes)
        if not shape.isValid():
            raise UnionFailed(f"cluster {cluster.cid}: the fused shape is not valid")
        polyhedra = shape_to_polyhedra(shape)
        volume = float(shape.Volume)
        if volume <= 0:
            raise UnionFailed(f"cluster {cluster.cid}: the fused shape has volume {volume}")
        poly_volume = 0.0
        for k, poly in enumerate(polyhedra):
            t = polyhedron_triangles(poly)
            if not is_watertight(t):
                raise UnionFailed(f"cluster {cluster.cid}: shell {k} of the fused shape is not closed and manifold")
            poly_volume += signed_volume(poly.vertices, t)
        # fuzzy fusion moves vertices by up to tol.fuzzy while OCC keeps its edge curves, so the
        # polyhedron through the vertices may differ from the solid by ~1e-7 of its volume
        if abs(poly_volume - volume) > 1e-6 * volume + 1e-9:
            raise UnionFailed(f"cluster {cluster.cid}: boundary volume {poly_volume} differs from the solid's {volume}")
        nsolids = len(shape.Solids)
        if nsolids > 1:
            notes.append(f"{nsolids} separate solids: the parts meet only along edges or at vertices, are less "
                         f"than the precision apart, or are apart but share a building id")
            if options.get("non_manifold") == "bridge":
                notes.append("non_manifold = 'bridge' is not available with the occ engine: kept as separate solids")
        return Building(bid=cluster.cid, members=members, polyhedra=polyhedra, volume=volume,
                        area=float(shape.Area), engine=self.name, shape=shape,
                        bottom_outlines=ground_outlines(polyhedra, GROUND_Z, tol.precision), notes=notes)

    def _singleton(self, cluster: Cluster, tol: Tolerances) -> Building:
        fp = cluster.footprints[0]
        try:
            solid = prism_solid(fp)
            poly = prism(fp)
        except CitySeamError as exc:
            raise UnionFailed(f"cluster {cluster.cid}: {exc}") from exc
        return Building(bid=cluster.cid, members=[fp.key], polyhedra=[poly], volume=prism_volume(fp),
                        area=prism_area(fp), engine=self.name, shape=solid,
                        bottom_outlines=prism_ground_outlines(fp, GROUND_Z, tol.precision))

    @staticmethod
    def _outer_solids(fused, cid: str, notes: list[str]):
        """A Solid (one) or Compound (several) of the fused solids, each reduced to its outer shell."""
        from cityseam.core.occ import part

        Part = part()
        solids = list(fused.Solids)
        if not solids:
            raise UnionFailed(f"cluster {cid}: the fuse gave no solid")
        out = []
        voids = 0
        for s in solids:
            if len(s.Shells) > 1:
                voids += len(s.Shells) - 1
                s = Part.Solid(s.OuterShell)
                if s.Volume < 0:
                    s.reverse()
            out.append(s)
        if voids:
            notes.append(f"{voids} enclosed void(s) filled (only the outer boundary is kept)")
        return out[0] if len(out) == 1 else Part.Compound(out)
