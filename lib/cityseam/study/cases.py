"""The cases of a wind-rose study: one OpenFOAM case per wind direction, from one round mesh.

Stage: volume mesh -> OpenFOAM case -> **study cases**. With ``[domain] shape = "round"`` the
volume mesh of the normal run serves every direction: ``DIR/study/dir_NNN/`` gets its own 0/,
constant/ and system/ for the wind from NNN degrees, and ``constant/polyMesh`` is a relative
symbolic link to the run's case (``DIR/openfoam/constant/polyMesh``), so the mesh is written once.
The round side patch ``sides`` is a freestream boundary: where the flux enters the domain it
imposes the log-law profile along the direction's flow, where it leaves it is zero-gradient; so
its inflow part (the faces whose outward normal points against the flow) follows the wind.
A rectangular domain is sized, surfaced, closed and meshed again per direction, aligned with it,
and each case carries its own polyMesh.

``DIR/study/study.json`` records what :mod:`.solve` and :mod:`.comfort` need: the directions and
their case folders, u_ref / z_ref / z0, the pedestrian height, the map resolution, the climate file,
the processors and the frame (CRS and origin of the local coordinates).
"""
from __future__ import annotations

import dataclasses
import json
import os
import tempfile
from typing import Optional

import numpy as np

from cityseam.core.io_util import atomic_dir, atomic_open
from cityseam.core.model import CitySeamError, no_progress

STUDY_JSON = "study.json"


def study_directions(cfg_study: dict) -> list[float]:
    """The study's wind directions (degrees clockwise from north, where the wind comes from), sorted.

    ``directions`` as given, or ``sectors`` = N equal sectors 0, 360/N, ...; [] when there is no study.
    """
    if cfg_study.get("directions"):
        return sorted(float(d) % 360.0 for d in cfg_study["directions"])
    n = int(cfg_study.get("sectors", 0) or 0)
    return [round(i * 360.0 / n, 6) for i in range(n)]


def case_name(wind_from: float) -> str:
    """The case folder of a direction: dir_000, dir_030, ...; dir_022p5 for 22.5 degrees."""
    d = float(wind_from) % 360.0
    if abs(d - round(d)) < 1e-6:
        return f"dir_{int(round(d)) % 360:03d}"
    return f"dir_{int(d):03d}p{f'{d:.6f}'.split('.')[1].rstrip('0')}"


def building_extent(points_xy: np.ndarray, wind_from: float) -> dict:
    """{"along": [a0, a1], "across": [c0, c1]}: the extent (m) of points (n,2) along the flow and its left normal."""
    from cityseam.domain import wind_vectors

    w, n = wind_vectors(wind_from)
    xy = np.asarray(points_xy, float)
    a, c = xy @ w, xy @ n
    return {"along": [float(a.min()), float(a.max())], "across": [float(c.min()), float(c.max())]}


def building_points(vm) -> np.ndarray:
    """(n,3) the mesh points on the building patches ("buildings" or "building_<id>")."""
    ids = [i for i, n in enumerate(vm.patch_names) if n == "buildings" or n.startswith("building_")]
    if not ids:
        raise CitySeamError("wind study: the volume mesh has no building patch")
    sel = np.isin(np.asarray(vm.bpatch), ids)
    return np.asarray(vm.points, float)[np.unique(np.asarray(vm.bfaces)[sel])]


def direction_spec(spec, wind_from: float, points_xy: np.ndarray):
    """A copy of the domain ``spec`` for the wind from ``wind_from`` degrees (round domains: same boundary)."""
    return dataclasses.replace(spec, wind_from=float(wind_from), building_extent=building_extent(points_xy, wind_from))


def side_inflow(vm, wind_from: float, patch: str = "sides") -> tuple[np.ndarray, np.ndarray]:
    """The inflow part of the side patch ``patch`` for the wind from ``wind_from`` degrees.

    Returns (centres (f,3) of the patch's faces in the local frame (m), inflow (f,) bool): a face
    is inflow where its outward normal points against the flow (the freestream boundary imposes
    the log-law profile there and lets the flow out elsewhere).
    """
    from cityseam.export.mesh.openfoam import face_topology

    if patch not in vm.patch_names:
        raise CitySeamError(f"wind study: the volume mesh has no {patch!r} patch (patches: {vm.patch_names})")
    topo = face_topology(vm)
    i = vm.patch_names.index(patch)
    s0, cnt = int(topo["patch_start"][i]), int(topo["patch_count"][i])
    tri = np.asarray(vm.points, float)[topo["faces"][s0:s0 + cnt]]
    return tri.mean(axis=1), inflow_faces(tri, wind_from)


def inflow_faces(tri: np.ndarray, wind_from: float) -> np.ndarray:
    """(f,) bool: the boundary triangles (f,3,3), oriented out of the domain, through which the wind from
    ``wind_from`` degrees enters (outward normal against the flow direction)."""
    from cityseam.domain import wind_vectors

    tri = np.asarray(tri, float)
    normal = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    return normal[:, :2] @ wind_vectors(wind_from)[0] < 0


def _link_polymesh(case_dir: str, target_case: str, final_case: str) -> None:
    """constant/polyMesh of ``case_dir`` as a link to ``target_case``'s, relative to the final case folder."""
    os.makedirs(os.path.join(case_dir, "constant"), exist_ok=True)
    rel = os.path.relpath(os.path.join(target_case, "constant", "polyMesh"), os.path.join(final_case, "constant"))
    os.symlink(rel, os.path.join(case_dir, "constant", "polyMesh"))


def write_study(cfg, site, outdir: str, progress=no_progress, cancel=None) -> tuple[str, dict]:
    """Write ``outdir/study`` (replaced as a whole): a case per direction and study.json.

    Round domain: the mesh of ``site.vmesh`` is linked from ``outdir/openfoam`` (written by the
    run's export before). Rectangle: the domain, surface, close and volume stages run again per
    direction. Returns (the study folder, the report section "study").
    """
    from cityseam.export.openfoam_case import write_case, write_case_setup

    directions = study_directions(cfg["study"])
    if not directions:
        raise CitySeamError("[study]: no directions (give directions = [...] or sectors = N)")
    if getattr(site.vmesh, "points", None) is None:
        raise CitySeamError(f"[study]: the wind study needs a tetrahedral mesh ([mesh] engine = netgen, gmsh or "
                            f"auto), not {type(site.vmesh).__name__}")
    main_case = os.path.join(outdir, "openfoam")
    final = os.path.join(outdir, "study")
    shape = site.spec.shape
    cases, inflow = {}, {}
    with atomic_dir(final) as tmp:
        for k, d in enumerate(directions):
            if cancel is not None:
                cancel.check()
            progress(f"study: {case_name(d)}", k / len(directions))
            name = case_name(d)
            cases[name] = d
            if shape == "round":
                bxy = building_points(site.vmesh)[:, :2]
                spec_d = direction_spec(site.spec, d, bxy)
                case_dir = os.path.join(tmp, name)
                write_case_setup(site.vmesh, spec_d, cfg["case"], case_dir, site.footprints.frame)
                if os.path.isdir(os.path.join(main_case, "constant", "polyMesh")):
                    _link_polymesh(case_dir, main_case, os.path.join(final, name))
                else:
                    from cityseam.export.mesh.openfoam import write_polymesh

                    write_polymesh(site.vmesh, os.path.join(case_dir, "constant", "polyMesh"))
                _, inn = side_inflow(site.vmesh, d)
                inflow[name] = round(float(inn.mean()), 4)
            else:
                vm, spec_d = _mesh_direction(cfg, site, d, progress, cancel)
                write_case(vm, spec_d, cfg["case"], os.path.join(tmp, name), site.footprints.frame)
        frame = site.footprints.frame
        meta = {
            "directions": directions,
            "cases": cases,
            "shape": shape,
            "mesh": "shared (constant/polyMesh linked)" if shape == "round" else "one per direction",
            "u_ref": float(cfg["case"]["u_ref"]), "z_ref": float(cfg["case"]["z_ref"]), "z0": float(cfg["case"]["z0"]),
            "iterations": int(cfg["case"]["iterations"]), "processors": int(cfg["case"].get("processors", 1)),
            "height": float(cfg["study"]["height"]), "resolution": float(cfg["study"]["resolution"]),
            "climate": cfg["study"]["climate"],
            "frame": dict(frame.to_dict(), crs_wkt=frame.crs_wkt),
            "inflow_fraction": inflow,
        }
        with atomic_open(os.path.join(tmp, STUDY_JSON), "w") as fh:
            json.dump(meta, fh, indent=1)
    progress("study: done", 1.0)
    report = {k: meta[k] for k in ("directions", "shape", "mesh", "processors", "inflow_fraction")}
    report["cases"] = sorted(cases)
    return final, report


def _mesh_direction(cfg, site, wind_from: float, progress, cancel):
    """A rectangular domain aligned with the wind from ``wind_from``: (volume mesh, domain spec)."""
    from cityseam import pipeline
    from cityseam.config import Config

    data = cfg.to_dict()
    data["domain"]["wind_from"] = float(wind_from)
    cfg_d = Config(data, cfg.source, cfg.base_dir)
    spec = pipeline.stage_domain(cfg_d, site.buildings)
    _, surface, _ = pipeline.stage_surface(cfg_d, site.footprints, site.buildings, spec, site.tol, cancel=cancel)
    closed = pipeline.stage_close(cfg_d, surface, spec, site.tol)
    with tempfile.TemporaryDirectory(prefix=f"cityseam-netgen-{os.getpid()}-") as work:
        vm = pipeline.stage_volume_mesh(cfg_d, closed, work, cancel=cancel)
    return vm, spec


def load_study(outdir: str) -> dict:
    """study.json of the run folder ``outdir`` (CitySeamError when there is no study)."""
    path = os.path.join(outdir, "study", STUDY_JSON)
    if not os.path.exists(path):
        raise CitySeamError(f"{path}: no wind study here (run `cityseam run` with a [study] section first)")
    with open(path) as fh:
        return json.load(fh)


def case_dirs(outdir: str, meta: Optional[dict] = None) -> dict[str, float]:
    """{case folder path: wind_from} of the study in ``outdir``."""
    meta = meta or load_study(outdir)
    return {os.path.join(outdir, "study", name): float(d) for name, d in meta["cases"].items()}
