"""STEP of the fluid domain (the solid bounded by the closed boundary), made with FreeCAD /
OpenCASCADE in its own child process so that FreeCAD's OpenCASCADE never meets Netgen's.

Coplanar triangles are merged into planar faces (``removeSplitter``) so that walls, roofs and the
domain sides come out as single B-rep faces; the terrain stays triangulated.
"""
from __future__ import annotations

import os

import numpy as np

from cityseam.core.child import report_progress, run_in_child
from cityseam.core.model import CitySeamError


def step_job(arrays: dict, params: dict) -> dict:
    """Child side: build a solid from triangles (p (n,3), f (m,3)) and export it as STEP to params["path"]."""
    from cityseam.core.occ import part

    Part = part()
    import FreeCAD
    import Mesh

    p = np.asarray(arrays["points"], float)
    f = np.asarray(arrays["faces"], np.int64)
    report_progress(0.1, f"STEP: {len(f)} triangles to a solid")
    mesh = Mesh.Mesh([[FreeCAD.Vector(*p[i]) for i in tri] for tri in f])
    shape = Part.Shape()
    shape.makeShapeFromMesh(mesh.Topology, float(params.get("tolerance", 1e-3)))
    solid = Part.makeSolid(shape)
    if params.get("merge_planar", True):
        report_progress(0.5, "STEP: merging coplanar faces")
        try:
            merged = solid.removeSplitter()
            if merged.isValid() and abs(merged.Volume - solid.Volume) <= 1e-6 * abs(solid.Volume):
                solid = merged
        except Exception:  # OCC may refuse on large meshes; the triangulated solid is still valid
            pass
    if solid.Volume < 0:
        solid.reverse()
    solid.exportStep(params["path"])
    return {"info": {"volume": float(solid.Volume), "faces": len(solid.Faces), "valid": bool(solid.isValid())}}


def write_step(vm, outdir: str, frame, name: str) -> list[str]:
    from cityseam.core.io_util import atomic_path

    path = os.path.join(outdir, f"{name}_fluid.step")
    with atomic_path(path) as tmp:
        try:
            _, info = run_in_child("cityseam.export.mesh.step:step_job",
                                   {"points": np.asarray(vm.points, float), "faces": np.asarray(vm.bfaces, np.int64)},
                                   {"path": tmp + ".step"})
        except CitySeamError as exc:
            raise CitySeamError(f"{path}: FreeCAD could not write the fluid domain: {exc}") from None
        os.replace(tmp + ".step", tmp)
    return [path]
