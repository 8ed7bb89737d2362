"""The cross-checking union engine ("crosscheck"): the walk and OpenCASCADE on every cluster, compared.

Per cluster both engines run; they agree when
  * volume and boundary area differ by at most ``REL_TOL`` (1e-9) relative -- or, where the walk
    snap-rounded crossings of part outlines to the grid, by no more than that rounding can change
    (:func:`snap_bounds`, a strict upper bound),
  * the bounding boxes differ by at most one grid step (tol.precision) on every side,
  * the symmetric difference (walk - occ) + (occ - walk), computed with OCC cut (and, because
    OCC's cut sometimes returns a whole operand on coincident faces, also as V_walk + V_occ -
    2 V_common; the smaller counts), has a volume of at most ``SYMDIFF_TOL`` (1e-6) of the
    cluster volume.
The walk's Building is returned when they agree (engine "walk", a note says it was checked); when
they disagree, OCC's is returned with a note naming the differences; when one engine fails, the
other one's result is returned (both failing raises UnionFailed). Every cluster's comparison is
kept on the engine (:attr:`CrosscheckEngine.results`); :func:`crosscheck_report` turns them into
report.json's ``buildings.crosscheck`` = {"checked", "agreed", "disagreed": [cluster ids], ...}.
"""
from __future__ import annotations

import numpy as np

from cityseam.core.model import Building, Cluster
from cityseam.core.tolerances import Tolerances

from . import UnionFailed

__all__ = ["CrosscheckEngine", "compare_buildings", "snap_bounds", "crosscheck_report", "REL_TOL", "SYMDIFF_TOL"]

REL_TOL = 1e-9
SYMDIFF_TOL = 1e-6


def _bbox(b: Building) -> np.ndarray:
    v = np.concatenate([np.asarray(p.vertices, float) for p in b.polyhedra])
    return np.concatenate([v.min(axis=0), v.max(axis=0)])


def _walk_shape(b: Building):
    from .walk import _shape

    return _shape(b.polyhedra)


def snap_bounds(cluster: Cluster, rounded: int, tol: Tolerances) -> tuple[float, float]:
    """Upper bounds (volume m^3, area m^2) of what snap-rounding ``rounded`` crossing points can change.

    A rounded point moves by at most precision / sqrt(2); it changes the ground area by at most that
    times the two pieces at it (each at most the longest part edge L), over the height range H.
    """
    if not rounded:
        return 0.0, 0.0
    L = max(float(np.linalg.norm(np.diff(np.vstack([r, r[:1]]), axis=0), axis=1).max())
            for fp in cluster.footprints for r in [np.asarray(fp.shell, float), *map(np.asarray, fp.holes)])
    H = max(fp.top for fp in cluster.footprints) - min(fp.base for fp in cluster.footprints)
    d = tol.precision / np.sqrt(2.0)
    return rounded * d * 2 * L * H, rounded * d * (4 * L + 4 * H)


def compare_buildings(walk: Building, occ: Building, tol: Tolerances, symdiff: bool = True,
                      bounds: tuple[float, float] = (0.0, 0.0)) -> dict:
    """Compare two unions of one cluster. Returns {"agree", "volume_rel", "area_rel", "bbox_max",
    "symdiff_rel", "problems": [str]} (symdiff_rel None when not computed).

    bounds: (volume, area) the walk's snap rounding may account for (:func:`snap_bounds`): a
    difference within REL_TOL or within that bound agrees.
    """
    problems = []
    scale = max(abs(occ.volume), 1e-12)
    vol_rel = abs(walk.volume - occ.volume) / scale
    area_rel = abs(walk.area - occ.area) / max(abs(occ.area), 1e-12)
    if vol_rel > REL_TOL and abs(walk.volume - occ.volume) > bounds[0]:
        problems.append(f"volume {walk.volume!r} vs {occ.volume!r} m^3 (rel. {vol_rel:.2e})")
    if area_rel > REL_TOL and abs(walk.area - occ.area) > bounds[1]:
        problems.append(f"area {walk.area!r} vs {occ.area!r} m^2 (rel. {area_rel:.2e})")
    bw, bo = _bbox(walk), _bbox(occ)
    bmax = float(np.abs(bw - bo).max())
    if bmax > tol.precision:
        problems.append(f"bounding boxes differ by {bmax:.6f} m")
    sd_rel = None
    if symdiff:
        try:
            ws = _walk_shape(walk)
            os_ = occ.shape if occ.shape is not None else _walk_shape(occ)
            # two estimates: (walk - occ) + (occ - walk), and V_walk + V_occ - 2 common. OCC's
            # booleans on coincident faces sometimes return a whole operand instead of the
            # difference (seen on Boston row houses); the smaller estimate is the credible one
            c1, c2 = ws.cut(os_), os_.cut(ws)
            cm = ws.common(os_)
            estimates = []
            if c1.isValid() and c2.isValid():
                estimates.append(c1.Volume + c2.Volume)
            if cm.isValid():
                estimates.append(max(0.0, abs(ws.Volume) + abs(os_.Volume) - 2.0 * cm.Volume))
            if not estimates:
                raise RuntimeError("OpenCASCADE cut and common gave invalid shapes")
            sd = min(estimates)
            if sd > 0.5 * scale and vol_rel <= 1e-6 and area_rel <= 1e-6:
                # equal volumes and areas yet "no overlap": the booleans failed, not the walk
                raise RuntimeError("OpenCASCADE cut/common returned whole operands although volumes "
                                   "and areas agree")
            sd_rel = sd / scale
            if sd_rel > SYMDIFF_TOL and sd > bounds[0]:
                problems.append(f"symmetric difference {sd:.6g} m^3 (rel. {sd_rel:.2e})")
        except Exception as exc:  # OCC cut failed: the comparison is incomplete, say so
            problems.append(f"symmetric difference not computable: {exc}")
    return {"agree": not problems, "volume_rel": vol_rel, "area_rel": area_rel, "bbox_max": bmax,
            "symdiff_rel": sd_rel, "problems": problems}


class CrosscheckEngine:
    """Run "walk" and "occ" on each cluster and compare (see the module docstring).

    results: one dict per cluster seen, {"cluster", "agree", "walk_failed", "occ_failed", ... as
    compare_buildings}; options["symdiff"] = False skips the (slow) OCC cut.
    """

    name = "crosscheck"

    def __init__(self) -> None:
        from .occ import OccEngine
        from .walk import WalkEngine

        self._walk = WalkEngine()
        self._occ = OccEngine()
        self.results: list[dict] = []

    def unite_cluster(self, cluster: Cluster, tol: Tolerances, options: dict) -> Building:
        options = options or {}
        walk = occ = None
        wf = of = None
        rounded = 0
        try:  # compared as OCC unites: contacts kept separate (OCC does not bridge); bridged when agreed
            walk, detail = self._walk.unite_cluster_detail(cluster, tol, dict(options, non_manifold="separate"))
            rounded = detail.rounded
        except UnionFailed as exc:
            wf = str(exc)
        try:
            occ = self._occ.unite_cluster(cluster, tol, options)
        except UnionFailed as exc:
            of = str(exc)
        res = {"cluster": cluster.cid, "walk_failed": wf, "occ_failed": of}
        if walk is None and occ is None:
            res["agree"] = False
            self.results.append(res)
            raise UnionFailed(f"cluster {cluster.cid}: walk failed ({wf}) and occ failed ({of})")
        if walk is None or occ is None:
            res["agree"] = False
            self.results.append(res)
            b = walk if walk is not None else occ
            b.notes.append(f"crosscheck: {'walk' if walk is None else 'occ'} failed: {wf or of}")
            return b
        res["rounded"] = rounded
        res.update(compare_buildings(walk, occ, tol, symdiff=options.get("symdiff", True),
                                     bounds=snap_bounds(cluster, rounded, tol)))
        self.results.append(res)
        if res["agree"]:
            if detail.nonmanifold and options.get("non_manifold", "bridge") == "bridge":
                walk = self._walk.unite_cluster(cluster, tol, options)
                walk.notes.append("crosscheck: walk and occ agree (compared before bridging)")
                return walk
            walk.shape = occ.shape if options.get("shape") else walk.shape
            walk.notes.append("crosscheck: walk and occ agree")
            return walk
        occ.notes.append("crosscheck: walk and occ disagree: " + "; ".join(res["problems"]))
        return occ

    def report(self) -> dict:
        """report.json's buildings.crosscheck for the clusters seen so far."""
        return crosscheck_report(self.results)


def crosscheck_report(results: list[dict]) -> dict:
    """{"checked", "agreed", "disagreed": [cluster ids], "walk_failed": [ids], "occ_failed": [ids],
    "max_volume_rel", "max_area_rel", "max_symdiff_rel", "details": [{"cluster", "problems"}]}."""
    agreed = [r for r in results if r.get("agree")]
    bad = [r for r in results if not r.get("agree")]

    def mx(key):
        vals = [r[key] for r in results if r.get(key) is not None]
        return float(max(vals)) if vals else None

    return {
        "checked": len(results),
        "agreed": len(agreed),
        "disagreed": [r["cluster"] for r in bad],
        "walk_failed": [r["cluster"] for r in results if r.get("walk_failed")],
        "occ_failed": [r["cluster"] for r in results if r.get("occ_failed")],
        "max_volume_rel": mx("volume_rel"),
        "max_area_rel": mx("area_rel"),
        "max_symdiff_rel": mx("symdiff_rel"),
        "details": [{"cluster": r["cluster"], "problems": r.get("problems", []) + [
            p for p in (r.get("walk_failed"), r.get("occ_failed")) if p]} for r in bad],
    }
