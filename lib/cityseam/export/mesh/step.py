"""STEP of the fluid domain (the solid bounded by the closed boundary), made with FreeCAD /
OpenCASCADE in its own child process so that FreeCAD's OpenCASCADE never meets Netgen's.

The boundary triangles are grouped into planar regions (cityseam.export.step_brep): walls, roofs,
each domain side and the top become single B-rep faces with their holes, the terrain stays
faceted. Edges are shared between faces by construction, so the shell is closed without sewing.
"""
from __future__ import annotations

import os

import numpy as np

from cityseam.core.child import report_progress, run_in_child
from cityseam.core.model import CitySeamError

VOLUME_RTOL = 1e-6
"""Largest relative difference allowed between the solid's volume and the tetrahedra's."""


def step_job(arrays: dict, params: dict) -> dict:
    """Child side: the solid bounded by triangles (points (n,3) m, faces (m,3), patch (m,)) to STEP.

    params: path (output file), volume (the tetrahedra's total volume, m^3), label (file named in errors).
    """
    from cityseam.core.occ import part
    from cityseam.export.step_brep import closed_solid

    Part = part()
    p = np.asarray(arrays["points"], float)
    f = np.asarray(arrays["faces"], np.int64)
    pa = np.asarray(arrays["patch"], np.int64)
    label = params.get("label", params["path"])
    report_progress(0.1, f"STEP: {len(f)} triangles to planar faces")
    solid, nfaces = closed_solid(Part, p, f, pa, lambda x: report_progress(0.1 + 0.6 * x, "STEP: planar faces"))
    report_progress(0.7, f"STEP: checking the solid of {nfaces} faces")
    if not solid.isValid():
        raise CitySeamError(f"{label}: the fluid-domain solid of {nfaces} faces is not valid")
    if not solid.Shells[0].isClosed():
        raise CitySeamError(f"{label}: the fluid-domain shell of {nfaces} faces is not closed")
    want = float(params["volume"])
    if abs(solid.Volume - want) > VOLUME_RTOL * abs(want):
        raise CitySeamError(f"{label}: the fluid-domain solid's volume {solid.Volume:.6g} m^3 differs from the "
                            f"tetrahedra's {want:.6g} m^3 by more than {VOLUME_RTOL:g} relative")
    report_progress(0.8, "STEP: writing")
    solid.exportStep(params["path"])
    return {"info": {"volume": float(solid.Volume), "faces": nfaces, "valid": True}}


def write_step(vm, outdir: str, frame, name: str) -> list[str]:
    from cityseam.core.io_util import atomic_path

    path = os.path.join(outdir, f"{name}_fluid.step")
    with atomic_path(path) as tmp:
        try:
            _, info = run_in_child("cityseam.export.mesh.step:step_job",
                                   {"points": np.asarray(vm.points, float), "faces": np.asarray(vm.bfaces, np.int64),
                                    "patch": np.asarray(vm.bpatch, np.int64)},
                                   {"path": tmp + ".step", "volume": float(vm.volumes().sum()), "label": path})
        except CitySeamError as exc:
            raise CitySeamError(f"{path}: FreeCAD could not write the fluid domain: {exc}") from None
        os.replace(tmp + ".step", tmp)
    return [path]
