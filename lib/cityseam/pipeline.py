"""The orchestrator: ingest -> footprints -> union -> domain -> surface -> close -> volume -> export.

Each ``stage_*`` function imports from the package of its stage, takes plain data and returns
plain data, so the CLI, the FreeCAD document objects and the macros all call the same functions.
:func:`run` chains them, times them, writes every output atomically and the run report
(report.json, rejected.geojson).
"""
from __future__ import annotations

import logging
import os
import tempfile
import time
from dataclasses import dataclass, field
from typing import Any, Optional

import numpy as np

from cityseam.core.model import CancelToken, CitySeamError, no_progress
from cityseam.core.report import Report
from cityseam.core.tolerances import Tolerances

from .config import Config

log = logging.getLogger(__name__)


@dataclass
class Site:
    """Everything a run has produced so far (stages fill it in order)."""

    cfg: Config
    tol: Tolerances
    footprints: Any = None  # footprints.FootprintSet
    buildings: list = field(default_factory=list)  # list[core.model.Building]
    spec: Any = None  # domain.DomainSpec
    ground: Any = None  # ingest.dem.Ground (or FlatGround, domain.EasedGround)
    surface: Any = None  # core.model.Surface (terrain + buildings, one open loop)
    closed: Any = None  # core.model.Surface (closed domain boundary)
    vmesh: Any = None  # volume.mesh.VolumeMesh


@dataclass
class RunResult:
    report: dict
    outputs: list[str]
    site: Site
    outdir: str


def tolerances(cfg: Config) -> Tolerances:
    """The run's tolerances, all derived from [project] precision."""
    return Tolerances.from_precision(cfg["project"]["precision"])


def _check(cancel: Optional[CancelToken]) -> None:
    if cancel is not None:
        cancel.check()


def stage_footprints(cfg: Config, tol: Tolerances, progress=no_progress):
    """Read, reproject, validate and repair the footprints (every feature accounted for); a terrain-only
    site (no [footprints] path) gets :func:`terrain_only_footprints`."""
    from cityseam.footprints import load_footprints

    if cfg["buildings"]["source"] == "model":  # a 3D city model: checked, repaired, one record per building
        from cityseam.models import load_model

        return load_model(cfg["model"], cfg["project"], tol, progress)
    if cfg.terrain_only():
        return terrain_only_footprints(cfg)
    bridge = cfg["buildings"]["bridge_width"] or 0.5 * cfg["terrain"]["near_edge"]
    cfg_fp = dict(cfg["footprints"], bridge_width=bridge if cfg["buildings"]["non_manifold"] == "bridge" else 0.0)
    return load_footprints(cfg_fp, cfg["project"], tol, progress, lidar=cfg["lidar"], raster=cfg["raster"])


def stage_buildings(cfg: Config, fset, tol: Tolerances, progress=no_progress, cancel=None):
    """Cluster touching footprints and unite each cluster with the configured engine."""
    from cityseam.union.cluster import cluster_footprints
    from cityseam.union.runner import unite

    if cfg["buildings"]["source"] == "model":  # parts and touching buildings united by the general walk
        from cityseam.models import unite_model

        return unite_model(fset, tol, {"non_manifold": cfg["buildings"]["non_manifold"], "bridge_width":
                                       cfg["buildings"]["bridge_width"] or 0.5 * cfg["terrain"]["near_edge"]},
                           progress, cancel)
    clusters = cluster_footprints(fset.footprints, tol)
    _check(cancel)
    options = {"non_manifold": cfg["buildings"]["non_manifold"],
               "bridge_width": cfg["buildings"]["bridge_width"] or 0.5 * cfg["terrain"]["near_edge"]}
    return unite(clusters, cfg["buildings"]["engine"], tol, options, progress, cancel)


def terrain_only_footprints(cfg: Config):
    """The empty FootprintSet of a terrain-only site, framed by its DEM: the target CRS is [project]
    crs or else the DEM's own (either must be projected in metres), the local origin the DEM's
    lower-left corner rounded down to 100 m (as the footprints' is); its ``site`` attribute is
    {"extent": the DEM's (xmin, ymin, xmax, ymax) in the local frame (m), "relief": the DEM's highest
    minus its lowest value (m)}, which size the domain (:func:`cityseam.domain.sizing.size_domain`)."""
    import math

    from osgeo import osr

    from cityseam.core.model import Frame
    from cityseam.footprints import FootprintSet
    from cityseam.ingest import dem as dem_io
    from cityseam.ingest import vector

    t = cfg["terrain"]
    path = t["dem"]
    src, band_no, _ = dem_io._open_dem(path, t)
    src_srs = dem_io._dem_srs(path, src, t)
    wanted = cfg["project"]["crs"]
    target = vector._srs_from_text(wanted, f"[project] crs = {wanted!r}") if wanted else src_srs
    if not vector._is_metric_projected(target):
        raise CitySeamError(f"{path}: a terrain-only site needs a projected CRS in metres; "
                            f"{vector.crs_label(target)} is not: set [project] crs (e.g. a UTM zone)")
    target.SetAxisMappingStrategy(osr.OAMS_TRADITIONAL_GIS_ORDER)
    gt, nx, ny = src.GetGeoTransform(), src.RasterXSize, src.RasterYSize
    corners = np.array([[gt[0] + i * nx * gt[1], gt[3] + j * ny * gt[5]] for i in (0, 1) for j in (0, 1)])
    if not src_srs.IsSame(target):
        ct = osr.CoordinateTransformation(src_srs, target)
        corners = np.asarray(ct.TransformPoints(corners), float)[:, :2]
    lo, hi = corners.min(axis=0), corners.max(axis=0)
    step = vector.ORIGIN_STEP
    origin = (float(math.floor(lo[0] / step) * step), float(math.floor(lo[1] / step) * step))
    try:
        zmin, zmax = src.GetRasterBand(band_no).ComputeRasterMinMax(False)
    except RuntimeError as exc:
        raise CitySeamError(f"{path}: cannot read the DEM's values: {exc}") from None
    frame = Frame(crs_wkt=target.ExportToWkt(), crs_name=vector.crs_label(target), origin=origin,
                  epsg=vector._epsg(target))
    fset = FootprintSet(frame=frame, footprints=[], records=[], source="", source_crs=frame.crs_name,
                        warnings=["terrain-only site: no [footprints], the domain is sized from the DEM"])
    fset.site = {"extent": (float(lo[0] - origin[0]), float(lo[1] - origin[1]), float(hi[0] - origin[0]),
                            float(hi[1] - origin[1])), "relief": float(zmax - zmin)}
    return fset


def footprint_extent(fset) -> tuple[float, float, float, float]:
    """(xmin, ymin, xmax, ymax) of all used footprints in the local frame; of a terrain-only site's DEM
    (:func:`terrain_only_footprints`) when it has no footprints."""
    site = getattr(fset, "site", None)
    if not fset.footprints and site is not None:
        return tuple(site["extent"])
    if not fset.footprints:
        raise CitySeamError(f"{fset.source}: no usable footprints (see the report for why each was rejected)")
    pts = np.concatenate([fp.shell for fp in fset.footprints])
    return (float(pts[:, 0].min()), float(pts[:, 1].min()), float(pts[:, 0].max()), float(pts[:, 1].max()))


def stage_domain(cfg: Config, buildings: list, fset=None):
    """Size the CFD domain from the buildings and the wind ([domain]), or from the DEM of a
    terrain-only site (``fset`` of :func:`terrain_only_footprints`); None when disabled."""
    if not cfg["domain"]["enabled"]:
        return None
    from cityseam.domain import size_domain

    site = getattr(fset, "site", None) if not buildings else None
    return size_domain(buildings, cfg["domain"], site=site)


def terrain_boundary(cfg: Config, fset, spec) -> np.ndarray:
    """The terrain's outer edge (k,2) CCW: the domain boundary, else the footprints' box plus [terrain] margin."""
    if spec is not None:
        return np.asarray(spec.boundary, float)
    xmin, ymin, xmax, ymax = footprint_extent(fset)
    m = cfg["terrain"]["margin"]
    return np.array([[xmin - m, ymin - m], [xmax + m, ymin - m], [xmax + m, ymax + m], [xmin - m, ymax + m]])


def stage_surface(cfg: Config, fset, buildings: list, spec, tol: Tolerances, progress=no_progress, cancel=None):
    """Load the ground under the terrain boundary and stitch the buildings into one seamless surface.

    Returns (ground, surface, report section "surface" with the ground's report under "ground", which
    also gives the share of the buildings' footprint area the DEM covers and warns of buildings on
    ground continued beyond it).
    """
    from cityseam.ingest import load_ground
    from cityseam.ingest.dem import building_coverage
    from cityseam.surface import build_surface

    boundary = terrain_boundary(cfg, fset, spec)
    lo, hi = boundary.min(axis=0), boundary.max(axis=0)
    ground = load_ground(cfg["terrain"], fset.frame, (lo[0], lo[1], hi[0], hi[1]), tol)
    ground_report = dict(getattr(ground, "report", {}) or {})
    coverage = building_coverage(ground, fset.footprints, tol)
    warnings = list(ground_report.get("warnings", [])) + coverage.pop("warnings", [])
    ground_report.update(coverage)
    if warnings:
        ground_report["warnings"] = warnings
    if spec is not None:
        from cityseam.domain import ease_ground

        ground = ease_ground(ground, spec)
    _check(cancel)
    landcover = None
    if cfg.data.get("landcover", {}).get("classes"):
        from cityseam.landcover import read_landcover

        landcover = read_landcover(cfg["landcover"], fset.frame)
    surface, rep = build_surface(buildings, ground, boundary, cfg["terrain"], cfg["footprints"], tol,
                                 progress, cancel, landcover=landcover)
    rep["ground"] = ground_report
    return ground, surface, rep


def stage_close(cfg: Config, surface, spec, tol: Optional[Tolerances] = None):
    """Close the seamless surface with sides and top into the fluid domain's boundary (named patches)."""
    from cityseam.domain import close_domain

    spec.set_z_top(float(np.max(surface.vertices[:, 2])))
    return close_domain(surface, spec, cfg["domain"], max_size=cfg["mesh"]["max_size"],
                        grading=cfg["mesh"]["grading"], tol=tol)


def stage_volume_mesh(cfg: Config, closed, workdir: Optional[str] = None, progress=no_progress, cancel=None):
    """Mesh the closed domain with the [mesh] engine; with [mesh] cells = "poly" attach the polyhedral dual."""
    from cityseam.volume.mesh import mesh_volume

    vm = mesh_volume(closed, cfg["mesh"], workdir, progress, cancel)
    if cfg["mesh"].get("cells", "tet") == "poly":
        from cityseam.export.polydual import attach_dual

        attach_dual(vm, cfg["mesh"], progress)
    return vm


def stage_export_buildings(cfg: Config, site: Site, outdir: str, progress=no_progress) -> list[str]:
    """Write the building solids in the [output] formats (progress: per file, with its size)."""
    from cityseam.export.buildings import write_buildings

    return write_buildings(site.buildings, outdir, cfg["output"]["formats"], site.footprints.frame, cfg.name,
                           progress=progress)


def stage_export_surface(cfg: Config, site: Site, outdir: str, surface_report: dict, accounting: dict,
                         progress=no_progress) -> list[str]:
    """The [output] surface_formats (surface_binary.stl, surface.vtu, ...), the Qt histograms, the
    rendered picture and report.html (progress: per file, with its size)."""
    from cityseam.export.quality_report import write_report_html
    from cityseam.export.surface import write_surface

    paths = write_surface(site.surface, outdir, formats=cfg["output"]["surface_formats"], stem="surface",
                          frame=site.footprints.frame, name=cfg.name, progress=progress)
    progress("export: report.html, the Qt histograms and the picture", 1.0)
    html = write_report_html(outdir, site.surface, surface_report, accounting, title=f"CitySeam: {cfg.name}")
    pngs = sorted(os.path.join(outdir, f) for f in os.listdir(outdir) if f.endswith(".png"))
    return paths + pngs + [html]


def stage_export_mesh(cfg: Config, site: Site, outdir: str) -> list[str]:
    """The volume mesh in the [mesh] formats and, with [case] enabled, the OpenFOAM case in DIR/openfoam."""
    from cityseam.export.mesh import write_mesh

    paths = write_mesh(site.vmesh, outdir, cfg["mesh"]["formats"], site.footprints.frame, cfg.name)
    if cfg["case"]["enabled"]:
        from cityseam.export.openfoam_case import write_case

        classes = (cfg.data.get("landcover") or {}).get("classes") or []
        cfg_case = dict(cfg["case"], patch_z0={f"terrain_{c['name']}": c["z0"] for c in classes},
                        patch_canopy={f"terrain_{c['name']}": c["canopy"] for c in classes if c.get("canopy")})
        paths.append(write_case(site.vmesh, site.spec, cfg_case, os.path.join(outdir, "openfoam"),
                                site.footprints.frame))
    return paths


EXPORT_PARTS = ("footprints", "buildings", "surface", "mesh")


def stage_export(cfg: Config, site: Site, outdir: str, report: Report, parts=EXPORT_PARTS,
                 progress=no_progress) -> list[str]:
    """Write the outputs of ``parts`` that ``site`` has, and fill the matching ``report`` sections.

    parts: any of EXPORT_PARTS: "footprints" (frame, accounting, rejected.geojson), "buildings"
    ([output] formats), "surface" (surface files, histograms, report.html), "mesh" ([mesh]
    formats and the OpenFOAM case). The report sections "buildings" and "surface" must already
    hold the stage reports (the surface export shows them). :func:`run` calls this after each
    stage, the workbench's Export object once; report.json itself is written by the caller.
    Returns the paths written.
    """
    paths: list[str] = []
    unknown = set(parts) - set(EXPORT_PARTS)
    if unknown:
        raise ValueError(f"stage_export: unknown parts {sorted(unknown)}; allowed are {list(EXPORT_PARTS)}")
    if "footprints" in parts and site.footprints is not None:
        from cityseam.footprints import write_rejected_geojson

        report.section("frame", site.footprints.frame.to_dict())
        report.section("footprints", site.footprints.summary())
        rejected = os.path.join(outdir, "rejected.geojson")
        write_rejected_geojson(site.footprints.records, rejected)
        paths.append(rejected)
    if "buildings" in parts and site.buildings:
        progress("export: buildings", 0.2)
        paths += stage_export_buildings(cfg, site, outdir, _within(progress, 0.2, 0.4))
    if "surface" in parts and site.surface is not None:
        progress("export: surface", 0.4)
        paths += stage_export_surface(cfg, site, outdir, report.data.get("surface", {}),
                                      report.data.get("footprints", {}), _within(progress, 0.4, 0.6))
    if "mesh" in parts and site.vmesh is not None:
        if site.spec is not None:
            report.section("domain", site.spec.report())
        report.section("mesh", site.vmesh.report())
        if getattr(site.vmesh, "poly", None) is not None:  # [mesh] cells = "poly"
            report.section("mesh", {"poly": site.vmesh.poly.report()})
        progress("export: volume mesh", 0.6)
        paths += stage_export_mesh(cfg, site, outdir)
    return paths


def _within(progress, lo: float, hi: float):
    """progress with its fractions mapped into [lo, hi] (a part of a stage reporting 0..1)."""
    return lambda message, fraction: progress(message, lo + (hi - lo) * fraction)


class _Stages:
    """Runs and times the stages into a Report."""

    def __init__(self, report: Report, progress):
        self.report = report
        self.progress = progress

    def __call__(self, name: str, func, *args, **kwargs):
        self.progress(f"{name}: start", 0.0)
        with self.report.timed(name):
            out = func(*args, **kwargs)
        self.progress(f"{name}: done", 1.0)
        return out


def check(cfg: Config, progress=no_progress) -> dict:
    """Validate the inputs without building geometry; return the footprint accounting with "frame" and "ground".

    The DEM is opened and read as :func:`run` reads it (CRS, band, size, values, nodata) under the
    footprints' box plus [terrain] margin, which it must cover. With [domain] enabled, run reads the
    larger domain instead, which is sized from the united buildings: its coverage is checked by run.
    """
    from cityseam.ingest.dem import load_ground

    tol = tolerances(cfg)
    fset = stage_footprints(cfg, tol, progress)
    summary = fset.summary()
    summary["frame"] = fset.frame.to_dict()
    if fset.footprints or getattr(fset, "site", None):  # else run stops at "no usable footprints"
        progress("check: terrain", 0.9)
        boundary = terrain_boundary(cfg, fset, None)
        lo, hi = boundary.min(axis=0), boundary.max(axis=0)
        summary["ground"] = load_ground(cfg["terrain"], fset.frame, (lo[0], lo[1], hi[0], hi[1]), tol).report
    return summary


def run(cfg: Config, outdir: Optional[str] = None, progress=no_progress,
        cancel: Optional[CancelToken] = None) -> RunResult:
    """Run the configured pipeline; write outputs and report.json into ``outdir``.

    One run at a time per folder: the outputs are written into a staging folder and moved into
    ``outdir`` at the end, report.json last (:mod:`cityseam.core.outdir`: what is replaced, moved
    aside or removed, and why). On failure report.json is still written (status "failed" with the
    error, the outputs staged so far, the previous run's other outputs under "previous_outputs") and
    the exception propagates; no output file is ever left half-written.
    """
    from cityseam.core.outdir import OutputDir

    if outdir is not None and not str(outdir).strip():
        raise CitySeamError("--out: an empty path; give a folder, or omit --out to use [output] dir")
    outdir = os.path.abspath(outdir or cfg["output"]["dir"])
    _check_output_names(cfg)
    report = Report(cfg.source, cfg.to_dict())
    tol = tolerances(cfg)
    site = Site(cfg=cfg, tol=tol)
    t_start = time.perf_counter()
    with OutputDir(outdir) as out:
        outputs: list[str] = []
        try:
            try:
                _run_stages(cfg, site, out.staging, report, outputs, progress, cancel)
            except OSError as exc:  # disk full, read-only or vanished folder: the user's to fix, not a bug
                raise CitySeamError(f"--out {outdir}: cannot write the outputs: {exc.strerror or exc}"
                                    + (f" ({exc.filename})" if exc.filename else "")) from None
            report.finish("ok")
        except BaseException as exc:
            stopped = isinstance(exc, KeyboardInterrupt) or type(exc).__name__ == "Cancelled"
            report.finish("cancelled" if stopped else "failed", f"{type(exc).__name__}: {exc}")
            try:
                _commit(out, report, outputs, finished=False)
            except OSError as exc2:  # the failed report cannot be written either: the first error is the news
                log.warning("%s: the failed run's report could not be written: %s", outdir, exc2)
            raise
        report.data["timings_s"]["wall"] = round(time.perf_counter() - t_start, 4)
        try:
            finals = _commit(out, report, outputs, finished=True)
        except OSError as exc:
            raise CitySeamError(f"--out {outdir}: cannot move the outputs into place: {exc.strerror or exc}"
                                + (f" ({exc.filename})" if exc.filename else "")) from None
    return RunResult(report=report.data, outputs=finals, site=site, outdir=outdir)


# output names that every run writes; a site name that makes a mesh file of the same name would overwrite it
RESERVED_STEMS = {"surface": "surface.vtu and surface.stl (the seamless surface)",
                  "report": "report.json and report.html"}


def _check_output_names(cfg: Config) -> None:
    """Refuse a site name whose files would overwrite the outputs every run writes."""
    if cfg.name in RESERVED_STEMS:
        how = "[project] name" if cfg["project"]["name"] else f"the config file's name ({os.path.basename(cfg.source)})"
        raise CitySeamError(f"{cfg.source}: {how} gives the site name {cfg.name!r}, whose mesh files would overwrite "
                            f"{RESERVED_STEMS[cfg.name]}; set [project] name to another name")


def _added(outputs: list, new: list) -> list:
    """outputs + new, refusing a path written twice (one writer would have overwritten another's file)."""
    seen = set(outputs)
    for p in new:
        if p in seen:
            raise CitySeamError(f"{p}: two outputs of this run have the same name; set [project] name to "
                                "another name")
        seen.add(p)
    return outputs + list(new)


def _check_case_source(cfg: Config, site: Site) -> None:
    """[case] source must lie in the domain: checked when the domain is sized, before any meshing."""
    src = list(cfg["case"].get("source") or [])
    if not src or site.spec is None or not cfg["case"]["enabled"]:
        return
    from shapely import Point, Polygon

    xy = np.asarray(src[:2], float) - np.asarray(site.footprints.frame.origin, float)[:2]
    if not Polygon(site.spec.boundary).contains(Point(*xy)):
        raise CitySeamError(f"{cfg.source}: [case] source = {src}: outside the CFD domain (the domain spans "
                            f"x {site.spec.boundary[:, 0].min() + site.footprints.frame.origin[0]:.1f} .. "
                            f"{site.spec.boundary[:, 0].max() + site.footprints.frame.origin[0]:.1f}, "
                            f"y {site.spec.boundary[:, 1].min() + site.footprints.frame.origin[1]:.1f} .. "
                            f"{site.spec.boundary[:, 1].max() + site.footprints.frame.origin[1]:.1f} "
                            "in the target CRS)")


def _run_stages(cfg: Config, site: Site, outdir: str, report: Report, outputs: list, progress, cancel) -> None:
    """The stages in order, each stage's outputs written into ``outdir`` (the staging folder) at once."""
    tol = site.tol
    stage = _Stages(report, progress)
    site.footprints = stage("footprints", stage_footprints, cfg, tol, progress)
    outputs[:] = _added(outputs, stage_export(cfg, site, outdir, report, ("footprints",)))
    _check(cancel)

    site.buildings, brep = stage("buildings", stage_buildings, cfg, site.footprints, tol, progress, cancel)
    report.section("buildings", brep)
    _check(cancel)

    outputs[:] = _added(outputs, stage("export_buildings", stage_export, cfg, site, outdir, report, ("buildings",),
                                       progress))
    _check(cancel)

    site.spec = stage("domain", stage_domain, cfg, site.buildings, site.footprints)
    _check_case_source(cfg, site)
    site.ground, site.surface, srep = stage("surface", stage_surface, cfg, site.footprints, site.buildings,
                                            site.spec, tol, progress, cancel)
    report.section("surface", srep)
    outputs[:] = _added(outputs, stage("export_surface", stage_export, cfg, site, outdir, report, ("surface",),
                                       progress))
    _check(cancel)

    if site.spec is not None:
        site.closed = stage("close", stage_close, cfg, site.surface, site.spec, tol)
        report.section("domain", site.spec.report())
        with tempfile.TemporaryDirectory(prefix=f"cityseam-netgen-{os.getpid()}-") as work:  # child.temp_prefix
            site.vmesh = stage("volume_mesh", stage_volume_mesh, cfg, site.closed, work, progress, cancel)
        outputs[:] = _added(outputs, stage("export_mesh", stage_export, cfg, site, outdir, report, ("mesh",)))
        study = cfg.data.get("study") or {}
        if site.vmesh is not None and (study.get("directions") or study.get("sectors")):
            from cityseam.study import write_study

            path, srep = stage("study", write_study, cfg, site, outdir, progress, cancel)
            report.section("study", srep)
            outputs.append(path)


def _commit(out, report: Report, outputs: list, finished: bool) -> list[str]:
    """Move the staged outputs into the output folder and write report.json (see core.outdir)."""
    named = []
    for p in outputs:
        final = out.final_path(p)
        if final not in named:
            named.append(final)

    def write_report(path: str, finals: list, previous: list) -> None:
        listed = named + [f for f in finals if f not in named and f not in
                          {os.path.dirname(n) for n in named if os.path.dirname(n) != out.path}]
        report.data["outputs"] = []
        report.add_outputs(listed)
        if previous:
            report.data["previous_outputs"] = list(previous)
        if out.moved_aside:
            report.data["moved_aside"] = list(out.moved_aside)
        if out.stale:
            report.data["stale_outputs"] = list(out.stale)
        report.write(path)

    finals = out.commit(write_report, finished=finished)
    return report.data["outputs"] + [finals[-1]]
