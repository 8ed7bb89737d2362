"""Wind study: one OpenFOAM case per wind direction (cityseam.study.write_study), solved on request,
and the pedestrian comfort map shown over the site.

Owns the [study] settings (directions or sectors, pedestrian height, map resolution, climate file);
[case] processors stays on the Export, whose case the study's cases copy. ``execute()`` writes the
cases into the site's ``OutputDir/study`` (after the Export has written ``OutputDir/openfoam``, whose
polyMesh a round domain's cases link). Solving is never part of a recompute (it takes minutes to
hours): :func:`solve_job` runs ``cityseam.study.solve`` and then the comfort maps on plain data
(the workbench's worker runs it in a thread), and :func:`load_solution` shows the result.

The object is a Mesh feature: after a solve its Mesh is the comfort map, one square per grid cell
of ``resolution`` m at ``height`` m above the terrain (the cell's terrain height from the mesh's
terrain patch, as the library samples it), in the site's local frame shown in FreeCAD's millimetres,
each square coloured by its comfort class (or speed ratio) through FaceColors.
"""
import json
import os

import numpy as np

from cityseam.core.model import CitySeamError

from . import base

SPEED_RATIO_STOPS = ((0.0, "#2c7bb6"), (0.3, "#abd9e9"), (0.6, "#ffffbf"), (0.9, "#fdae61"), (1.2, "#d7191c"))
COMFORT_MAP = "comfort class"
NO_MAP = "none"
EXPORT_NOUNS = ("footprints", "buildings", "domain", "surface", "volume_mesh")


def _hex_rgb(c: str) -> tuple:
    c = c.lstrip("#")
    return tuple(int(c[i:i + 2], 16) / 255.0 for i in (0, 2, 4))


def ratio_colors(K: np.ndarray) -> np.ndarray:
    """(n,3) RGB (0..1) of speed ratios K (n,): linear between :data:`SPEED_RATIO_STOPS`, clamped."""
    xs = np.array([s for s, _c in SPEED_RATIO_STOPS])
    rgb = np.array([_hex_rgb(c) for _s, c in SPEED_RATIO_STOPS])
    K = np.clip(np.asarray(K, float), xs[0], xs[-1])
    return np.stack([np.interp(K, xs, rgb[:, i]) for i in range(3)], axis=1)


class StudyProxy(base.StageProxy):
    Type = "CitySeam::Study"
    NOUN = "study"
    SECTIONS = ("study",)
    READS = None
    LINKS = (("Source", "the Export whose OpenFOAM case the study's cases copy (its volume mesh, domain and "
              "[case] settings, processors included)", True),)
    OUTPUTS = (("App::PropertyPath", "StudyDir", "the folder of the study's cases (OutputDir/study)"),
               ("App::PropertyStringList", "Cases", "the case folders, one per direction (dir_NNN)"),
               ("App::PropertyString", "SolveStatus", "outcome of the last solve (ok, failed, cancelled; "
                "empty: not solved)"),
               ("App::PropertyStringList", "CaseSummary", "per case of the last solve: status, iterations, "
                "final residuals, wall time"),
               ("App::PropertyStringList", "Legend", "the map's legend: '#rrggbb<TAB>name<TAB>area %' per entry"),
               ("App::PropertyColorList", "FaceColors", "colour of each square of the comfort map"),
               ("App::PropertyInteger", "MapCells", "grid cells shown in the comfort map"))

    def declare_properties(self, obj, seed=None):
        super().declare_properties(obj, seed)
        base.declare(obj, "App::PropertyInteger", "Jobs", "Solve",
                     "cases solved at a time (cityseam solve --jobs); 0: the cores // [case] processors")
        if base.declare(obj, "App::PropertyEnumeration", "Map", "Display",
                        "what the map shows: the comfort class (with a climate file) or the speed ratio "
                        "|U| / u_ref of one direction"):
            obj.Map = [NO_MAP]

    def onChanged(self, obj, prop):
        if prop == "Map" and "Restore" not in obj.State and getattr(self, "_showing", False) is False:
            if "MapCells" in obj.PropertiesList and obj.StudyDir and obj.Map != NO_MAP:
                try:
                    show_map(obj)
                except Exception as exc:  # a missing or unreadable result: say so, keep the document
                    import FreeCAD
                    FreeCAD.Console.PrintWarning(f"CitySeam {obj.Label}: map not shown ({exc})\n")

    def step_inputs(self, obj):
        export = obj.Source
        found = {o.Proxy.NOUN: o for o in base.chain(export)} if export is not None else {}
        return [found.get(n) for n in EXPORT_NOUNS] + [export]

    def compute(self, cfg, tol, inputs, progress, cancel):
        from cityseam.study import write_study

        from .export import site_from_results

        r = dict(zip(EXPORT_NOUNS, inputs[:-1]))
        if r.get("volume_mesh") is None:
            raise CitySeamError(f"{cfg.source}: a wind study needs the site's volume mesh (the Export's source)")
        site = site_from_results(cfg, tol, r)
        path, report = write_study(cfg, site, cfg["output"]["dir"], progress, cancel)
        return {"dir": path, "report": report, "outdir": cfg["output"]["dir"]}

    def apply(self, obj, result):
        obj.StudyDir = result["dir"]
        obj.Cases = list(result["report"]["cases"])
        base.set_report(obj, result["report"])
        load_solution(obj)  # the cases were rewritten: show what is solved of them (nothing, at first)


def make_study(doc, export, seed=None, name: str = "Study"):
    """A wind Study of the case ``export`` writes (``seed``: {"study": {...}} for the new properties)."""
    obj = doc.addObject("Mesh::FeaturePython", name)
    StudyProxy(obj, seed)
    obj.Source = export
    obj.Label = "Wind study"
    base.attach_view_provider(obj, "study")
    return obj


def outdir_of(obj) -> str:
    """The run folder of the study (the one holding study/ and comfort/), from its StudyDir or the site."""
    if obj.StudyDir:
        return os.path.dirname(os.path.abspath(obj.StudyDir))
    site = base.find_site(obj)
    return os.path.abspath(site.OutputDir) if site is not None else ""


def solve_job(outdir: str, jobs: int = 0):
    """A function ``job(progress, cancel)`` that solves the study in ``outdir`` and writes its comfort maps.

    Plain data only (no document access), so the worker runs it in a thread. progress(message,
    fraction) gets the whole study's fraction: the cases' iterations, then the comfort maps (the
    last 10 %). cancel: a CancelToken; cancelling stops the running solvers. The job returns
    {"solve": study/report.json's content, "comfort": comfort.json's content or None}; comfort
    maps are written when every case solved, with the speed ratios always and the comfort classes
    when the study has a climate file.
    """
    def job(progress, cancel):
        from cityseam.study.cases import load_study
        from cityseam.study.comfort import write_comfort
        from cityseam.study.solve import solve_study

        meta = load_study(outdir)
        n = max(1, len(meta["cases"]))
        done: dict = {}

        def case_progress(name, iteration, total, residuals):
            done[name] = iteration / max(1, total) if residuals.get("status") is None else 1.0
            res = " ".join(f"{f} {residuals[f]:.2e}" for f in ("Ux", "p", "k") if f in residuals)
            tail = f" {residuals['status']}" if residuals.get("status") else ""
            progress(f"{name}: iteration {iteration}/{total} {res}{tail}".rstrip(), 0.9 * sum(done.values()) / n)

        rep = solve_study(outdir, jobs=jobs or None, progress=case_progress, poll=0.5, cancel=cancel)
        comfort = None
        if rep["status"] == "ok":
            def comfort_progress(message, fraction):
                progress(message, 0.9 + 0.1 * fraction)
            comfort = write_comfort(outdir, progress=comfort_progress)
        return {"solve": rep, "comfort": comfort}
    return job


def solve(obj, progress=None, cancel=None) -> dict:
    """Solve the study of ``obj`` now (headless: blocks) and show its comfort map; returns the job's result."""
    result = solve_job(outdir_of(obj), int(obj.Jobs))(progress or base.console_progress(obj.Label), cancel)
    load_solution(obj)
    return result


def _read_json(path: str):
    try:
        with open(path) as fh:
            return json.load(fh)
    except (OSError, ValueError):
        return None


def load_solution(obj) -> None:
    """Show the last solve of ``obj``'s study: the cases' summary and its comfort map (nothing when unsolved)."""
    outdir = outdir_of(obj)
    rep = _read_json(os.path.join(outdir, "study", "report.json")) if outdir else None
    obj.SolveStatus = rep.get("status", "") if rep else ""
    lines = []
    for name, c in sorted((rep or {}).get("cases", {}).items()):
        res = ", ".join(f"{f} {v:.2e}" for f, v in c.get("final_residuals", {}).items() if f in ("Ux", "p"))
        lines.append(f"{name}: {c['status']}, {c['iterations']} iterations"
                     f"{' (converged)' if c.get('converged') else ''}, {res}, {c.get('wall_s', 0):.1f} s")
    obj.CaseSummary = lines
    maps = map_choices(outdir)
    current = obj.Map
    obj.Proxy._showing = True
    try:
        obj.Map = maps
        obj.Map = current if current in maps else maps[0]
    finally:
        obj.Proxy._showing = False
    show_map(obj)


def map_choices(outdir: str) -> list:
    """The maps a solved study offers: the comfort class (with a climate), then the speed ratio per direction."""
    comfort = _read_json(os.path.join(outdir, "comfort", "comfort.json")) if outdir else None
    if not comfort:
        return [NO_MAP]
    out = [COMFORT_MAP] if "classes" in comfort else []
    return out + [f"speed ratio {name}" for name in sorted(comfort.get("directions", {}))]


def comfort_map(outdir: str, which: str) -> dict:
    """The comfort map ``which`` of the solved study in ``outdir`` as plain arrays.

    Returns {"triangles": (2c,3,3) float m, local frame, two per shown grid cell, at [study] height
    above the terrain; "colors": (2c,3) RGB 0..1; "cells": c; "legend": [(hex, name, area fraction)]}.
    The values are read back from the GeoTIFFs `cityseam comfort` wrote (comfort.tif band 1 the
    class, band 2 the safety flag; speed_ratio_dir_NNN.tif), the grid and terrain heights from the
    first case's polyMesh, as the library sampled them.
    """
    from osgeo import gdal

    from cityseam.study.cases import case_dirs, load_study
    from cityseam.study.climate import LAWSON_LDDC
    from cityseam.study.comfort import NODATA, site_grid

    meta = load_study(outdir)
    first = next(iter(case_dirs(outdir, meta)))
    res, height = float(meta["resolution"]), float(meta["height"])
    grid, zt, inside, _roofs = site_grid(os.path.join(first, "constant", "polyMesh"), res)
    if which == COMFORT_MAP:
        path = os.path.join(outdir, "comfort", "comfort.tif")
    else:
        path = os.path.join(outdir, "comfort", f"speed_ratio_{which.rsplit(' ', 1)[-1]}.tif")
    ds = gdal.Open(path) if os.path.exists(path) else None
    if ds is None:
        raise CitySeamError(f"{path}: no such map (run Solve first)")
    if (ds.RasterYSize, ds.RasterXSize) != zt.shape:
        raise CitySeamError(f"{path}: {ds.RasterXSize} x {ds.RasterYSize} cells, the study's grid has "
                            f"{grid.nx} x {grid.ny}")
    band = ds.GetRasterBand(1).ReadAsArray()
    legend = []
    if which == COMFORT_MAP:
        unsafe = ds.GetRasterBand(2).ReadAsArray() > 0 if ds.RasterCount > 1 else np.zeros(band.shape, bool)
        show = (band > 0) & np.isfinite(zt)
        colors = np.zeros(band.shape + (3,))
        n = max(int(show.sum()), 1)
        for c in LAWSON_LDDC["classes"]:
            colors[band == c.code] = _hex_rgb(c.color)
            legend.append((c.color, c.name, float(((band == c.code) & show).sum()) / n))
        safety = LAWSON_LDDC["safety"]
        colors[unsafe] = _hex_rgb(safety.color)
        legend.append((safety.color, f"{safety.name} (> {safety.threshold:g} m/s more than "
                       f"{100 * safety.limit:.3g} % of the time)", float((unsafe & show).sum()) / n))
    else:
        K = band.astype(float)
        show = (K != NODATA) & np.isfinite(K) & np.isfinite(zt)
        colors = np.zeros(band.shape + (3,))
        colors[show] = ratio_colors(K[show])
        vals = K[show]
        for i, (s, c) in enumerate(SPEED_RATIO_STOPS):
            hi = SPEED_RATIO_STOPS[i + 1][0] if i + 1 < len(SPEED_RATIO_STOPS) else np.inf
            name = f"K {s:g} - {hi:g}" if np.isfinite(hi) else f"K >= {s:g}"
            legend.append((c, name, float(((vals >= s) & (vals < hi)).mean()) if len(vals) else 0.0))
    X, Y = grid.centres()
    x, y, z = X[show], Y[show], zt[show] + height
    h = 0.5 * res
    a = np.stack([x - h, y - h, z], axis=1)
    b = np.stack([x + h, y - h, z], axis=1)
    c_ = np.stack([x + h, y + h, z], axis=1)
    d = np.stack([x - h, y + h, z], axis=1)
    tri = np.stack([np.stack([a, b, c_], axis=1), np.stack([a, c_, d], axis=1)], axis=1).reshape(-1, 3, 3)
    rgb = np.repeat(colors[show], 2, axis=0)
    return {"triangles": tri, "colors": rgb, "cells": int(show.sum()), "legend": legend}


def show_map(obj) -> None:
    """Set obj.Mesh, FaceColors, MapCells and Legend from the chosen map (empty when unsolved)."""
    import Mesh

    if obj.Map == NO_MAP:
        obj.Mesh = Mesh.Mesh()
        obj.FaceColors = []
        obj.MapCells = 0
        obj.Legend = []
        return
    m = comfort_map(outdir_of(obj), obj.Map)
    obj.Mesh = Mesh.Mesh((base.MODEL_SCALE * m["triangles"]).reshape(-1, 3).tolist())
    obj.FaceColors = [tuple(c) for c in m["colors"].tolist()]
    obj.MapCells = m["cells"]
    obj.Legend = [f"{c}\t{name}\t{100 * frac:.1f} %" for c, name, frac in m["legend"]]
