"""Run a union engine over all clusters, containing failures per cluster.

A cluster the engine cannot unite is reported (its id and why) and kept as separate solids --
one Building per member prism, with a note -- and the run goes on (City4CFD's per-building
failure containment). ``cityseam.union`` re-exports :func:`unite`.
"""
from __future__ import annotations

import time
from typing import Optional

from cityseam.core.model import Building, Cancelled, CancelToken, CitySeamError, Cluster, count_rate, no_progress
from cityseam.core.tolerances import Tolerances

from .solids import prism, prism_area, prism_ground_outlines, prism_volume

__all__ = ["unite", "separate_buildings"]

GROUND_Z = 0.0


def separate_buildings(cluster: Cluster, tol: Tolerances, why: str) -> list[Building]:
    """The members of ``cluster`` as separate prisms, one Building each (bid ``<cid>.<k>``).

    Building.shape is left None (exporters build solids from the arrays when needed).
    A member whose prism cannot be built at all is left out and named in the notes of the others.
    """
    out = []
    lost = []
    for k, fp in enumerate(cluster.footprints):
        try:
            poly = prism(fp)
        except CitySeamError as exc:
            lost.append(f"{fp.key} ({exc})")
            continue
        out.append(Building(bid=f"{cluster.cid}.{k}", members=[fp.key], polyhedra=[poly], volume=prism_volume(fp),
                            area=prism_area(fp), engine="separate",
                            bottom_outlines=prism_ground_outlines(fp, GROUND_Z, tol.precision),
                            notes=[f"cluster {cluster.cid} could not be united: {why}; kept as separate solids"]))
    if lost:
        for b in out:
            b.notes.append("members without a solid: " + ", ".join(lost))
    return out


def unite(clusters: list[Cluster], engine: str, tol: Tolerances, options: dict, progress=no_progress,
          cancel: Optional[CancelToken] = None) -> tuple[list[Building], dict]:
    """Unite every cluster with the named engine.

    Returns (buildings in cluster order, report) with report = {"engine", "count" (buildings),
    "clusters", "failed_clusters" (cluster ids), "failures" ([{"cluster", "members", "reason"}]),
    "volume_m3", "area_m2" (boundary surface area), "notes" ([{"building", "note"}]: separate solids,
    filled voids, fallbacks), "solids" (closed solids in all buildings)}.
    Raises RegistryError (a CitySeamError and KeyError) for an unknown or unavailable engine name and
    Cancelled when ``cancel`` is set.
    """
    from . import UnionFailed, get_engine

    eng = get_engine(engine)
    buildings: list[Building] = []
    failures = []
    fallbacks = []
    n = len(clusters)
    progress(f"union ({engine}): {n:,} clusters", 0.0)
    done, t0 = 0, time.perf_counter()
    for batch in _batches(clusters, eng):
        if cancel is not None:
            cancel.check()
        for cluster, got in zip(batch, _unite_batch(eng, batch, tol, options)):
            if not isinstance(got, Exception):
                buildings.append(got)
                continue
            # an engine bug must not lose the whole city: report it per cluster
            why = str(got) if isinstance(got, UnionFailed | CitySeamError) else f"{type(got).__name__}: {got}"
            rescued = _fallback(engine, cluster, tol, options, why)
            if rescued is not None:
                fallbacks.append({"cluster": cluster.cid, "engine": rescued.engine, "reason": why})
                buildings.append(rescued)
                continue
            failures.append({"cluster": cluster.cid, "members": [fp.key for fp in cluster.footprints], "reason": why})
            buildings.extend(separate_buildings(cluster, tol, why))
        done += len(batch)
        progress(f"union ({engine}): {count_rate(done, n, time.perf_counter() - t0, 'clusters')}", done / max(n, 1))
    report = {
        "engine": engine,
        "count": len(buildings),
        "clusters": n,
        "failed_clusters": [f["cluster"] for f in failures],
        "failures": failures,
        "volume_m3": float(sum(b.volume for b in buildings)),
        "area_m2": float(sum(b.area for b in buildings)),
        "notes": [{"building": b.bid, "note": n} for b in buildings for n in b.notes],
        "solids": int(sum(len(b.shape.Solids) if b.shape is not None else len(b.polyhedra) for b in buildings)),
        "fallbacks": fallbacks,
    }
    if hasattr(eng, "report"):
        report["crosscheck"] = eng.report()
    return buildings, report


BATCH_PARTS = 2000
"""Footprints per joint call of an engine that unites many clusters at once (unite_clusters: the
walk does a whole batch in one arrangement, far faster than one walk per cluster: bench/README.md);
batches keep progress and Cancel responsive. Engines without unite_clusters go one cluster at a time."""


def _batches(clusters: list[Cluster], eng):
    """Consecutive runs of clusters: up to BATCH_PARTS footprints each (one cluster per run when the
    engine has no unite_clusters, or about 200 runs in all for progress, whichever is smaller)."""
    if not hasattr(eng, "unite_clusters"):
        per = max(1, len(clusters) // 200)
        for i in range(0, len(clusters), per):
            yield clusters[i:i + per]
        return
    run, parts = [], 0
    for cl in clusters:
        if run and parts + len(cl.footprints) > BATCH_PARTS:
            yield run
            run, parts = [], 0
        run.append(cl)
        parts += len(cl.footprints)
    if run:
        yield run


def _unite_batch(eng, batch: list[Cluster], tol: Tolerances, options: dict) -> list:
    """Per cluster of ``batch``: its Building or the exception the engine raised for it."""
    if hasattr(eng, "unite_clusters") and len(batch) > 1:
        try:
            return eng.unite_clusters(batch, tol, options)
        except Cancelled:
            raise
        except Exception:  # the joint call itself broke: one at a time, so only the bad cluster fails
            pass
    out = []
    for cluster in batch:
        try:
            out.append(eng.unite_cluster(cluster, tol, options))
        except Cancelled:
            raise
        except Exception as exc:
            out.append(exc)
    return out


FALLBACK_ENGINE = {"walk": "occ", "occ": "walk"}
"""The engine that gets a second try at a cluster the configured engine could not unite."""


def _fallback(engine: str, cluster: Cluster, tol: Tolerances, options: dict, why: str) -> Optional[Building]:
    """The cluster united by the fallback engine (with a note saying why), or None when that fails too."""
    from . import get_engine

    other = FALLBACK_ENGINE.get(engine)
    if other is None or len(cluster.footprints) < 2:
        return None
    try:
        b = get_engine(other).unite_cluster(cluster, tol, options)
    except Cancelled:
        raise
    except Exception:
        return None
    b.notes.append(f"united by the {other} engine: the {engine} engine failed ({why})")
    return b
