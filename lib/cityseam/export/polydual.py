"""Polyhedral cells (``[mesh] cells = "poly"``): the dual of the tetrahedral mesh, made by OpenFOAM's polyDualMesh.

Stage: volume mesh -> **polyhedral dual** -> export (the "openfoam" format and the OpenFOAM case).
:func:`attach_dual` writes the tetrahedral polyMesh into a temporary case, runs
``polyDualMesh FEATURE_ANGLE -overwrite`` there (one cell per mesh point, so about a fifth of the
tetrahedra: each cell gathers the tetrahedra around one point), runs checkMesh on the result and
attaches it to the volume mesh as ``vm.poly`` (a :class:`PolyMesh`). The OpenFOAM writers
(:func:`cityseam.export.mesh.openfoam.write_openfoam`, :func:`cityseam.export.openfoam_case.write_case`
and ``write_case_setup``) then write the polyhedra; the formats that need tetrahedra
(:data:`TET_ONLY_FORMATS`) keep writing ``vm`` itself. Patches keep their names, types and order
(polyDualMesh keeps the patches; :func:`dualize_case` compares the boundary file before and after).

A known limit of the dual, reported rather than hidden: the cell of a point on a convex building
edge wraps around the edge (an L in section). Where its arms are long and thin its centroid lies
beyond the walls, and checkMesh counts those walls' face pyramids as "incorrectly oriented"
(``quality.failed_checks`` in the report; the cells are valid and simpleFoam runs on them). Neither
``-concaveMultiCells`` (it splits those cells but adds non-orthogonal and skewed faces, and keeps
twice the cells) nor merging the cells with their neighbours cleared the check on the OKC sample.
"""
from __future__ import annotations

import os
import re
import shutil
import tempfile
import time
import weakref

import numpy as np

from cityseam.core.io_util import atomic_dir, atomic_open
from cityseam.core.model import CitySeamError, no_progress
from cityseam.volume.snappy import FoamMesh, parse_checkmesh, read_boundary

FEATURE_ANGLE = 60.0
"""polyDualMesh's feature angle (deg): a boundary edge whose faces' normals differ by more than this keeps
its sharp edge in the dual (the eaves and wall corners of buildings, 90 deg); the gentle folds of a DEM
terrain (well under 60 deg between neighbouring triangles) are smoothed over. Patch edges are always kept."""
TET_ONLY_FORMATS = ("fluent", "gmsh", "vtu", "stl", "step", "vol")
"""[mesh] formats that keep the tetrahedra when cells = "poly" (their writers take tetrahedra)."""


class PolyMesh(FoamMesh):
    """The polyhedral dual of a tetrahedral mesh (a :class:`cityseam.volume.snappy.FoamMesh`: its polyMesh
    folder, patch names and types in boundary order, checkMesh's figures). ``info`` holds the figures of
    :func:`attach_dual` (cells before, the feature angle, seconds per step)."""

    def report(self) -> dict:
        c = self.check
        return {
            "cells": "poly",
            "tool": "polyDualMesh",
            "cells_before": self.info.get("cells_before"),
            "cells_after": c.get("cells"),
            "cell_types": dict(c.get("cell_types", {})),
            "points": c.get("points"),
            "faces": c.get("faces"),
            "patches": dict(self.patch_faces),
            "volume_m3": c.get("volume_m3"),
            "quality": {"checkmesh_ok": c.get("ok"), "failed_checks": list(c.get("failed_checks", [])),
                        "max_non_orthogonality_deg": c.get("max_non_orthogonality_deg"),
                        "mean_non_orthogonality_deg": c.get("mean_non_orthogonality_deg"),
                        "max_skewness": c.get("max_skewness")},
            "feature_angle_deg": self.info.get("feature_angle_deg"),
            "seconds": dict(self.info.get("seconds", {})),
            "tetrahedral_formats": "the formats " + ", ".join(TET_ONLY_FORMATS) + " keep the tetrahedra",
        }


# ----------------------------------------------------------------------------------------------
# reading and writing an ASCII polyMesh

def _foam_body(path: str) -> str:
    with open(path, encoding="utf-8", errors="replace") as fh:
        text = fh.read()
    text = re.sub(r"//[^\n]*", "", text)
    start = text.index("}", text.index("FoamFile")) + 1
    m = re.search(r"\d+\s*\(", text[start:])
    if m is None:
        raise CitySeamError(f"{path}: no list found (an ASCII OpenFOAM file was expected)")
    return text[start + m.end() - 1:text.rfind(")") + 1]


def _labels(path: str) -> np.ndarray:
    return np.array(_foam_body(path).strip()[1:-1].split(), np.int64)


# ----------------------------------------------------------------------------------------------
# running polyDualMesh

def one_line_faces(path: str) -> int:
    """Rewrite a polyMesh ``faces`` file with every face on one line, ``n(v0 v1 ...)``; return the face count.

    OpenFOAM writes a face of more than 10 vertices over several lines (its count, "(", one label per
    line, ")"); polyDualMesh makes such faces, and CitySeam's polyMesh readers take one face per line.
    """
    with open(path, encoding="utf-8", errors="replace") as fh:
        text = fh.read()
    start = text.index("}", text.index("FoamFile")) + 1
    m = re.search(r"^\s*(\d+)\s*\(", text[start:], re.M)
    if m is None:
        raise CitySeamError(f"{path}: no face list found (an ASCII polyMesh was expected)")
    body = text[start + m.end():text.rfind(")")]
    tok = body.replace("(", " ").replace(")", " ").split()
    lines, i = [], 0
    while i < len(tok):
        n = int(tok[i])
        lines.append(f"{n}({' '.join(tok[i + 1:i + 1 + n])})\n")
        i += n + 1
    if len(lines) != int(m.group(1)):
        raise CitySeamError(f"{path}: {len(lines)} faces read, the file says {m.group(1)}")
    with atomic_open(path, "w") as fh:
        fh.write(text[:start] + f"\n\n{len(lines)}\n(\n" + "".join(lines) + ")\n")
    return len(lines)


def _run(command: str, case: str, log: str, timeout: float) -> str:
    from cityseam.export.openfoam_case import foam_run

    r = foam_run(f"{command} > {log} 2>&1", case, timeout=timeout)
    with open(os.path.join(case, log), encoding="utf-8", errors="replace") as fh:
        text = fh.read()
    if r.returncode != 0 and not log.startswith("log.checkMesh"):
        raise CitySeamError(f"[mesh] cells = \"poly\": {command.split()[0]} failed "
                            f"(exit {r.returncode}): {text[-800:]}")
    return text


def dualize_case(case: str, feature_angle: float = FEATURE_ANGLE, timeout: float = 3600,
                 progress=no_progress) -> dict:
    """Replace the polyMesh of the OpenFOAM case ``case`` (system/controlDict present) by its polyhedral dual.

    Runs ``polyDualMesh <feature_angle> -overwrite`` (log.polyDualMesh), then checkMesh (log.checkMesh).
    Returns {"cells_before", "check" (:func:`cityseam.volume.snappy.parse_checkmesh`'s figures), "seconds",
    "feature_angle_deg"}; raises CitySeamError when an OpenFOAM tool fails or a patch is lost or renamed.
    """
    poly = os.path.join(case, "constant", "polyMesh")
    before = [(p["name"], p["type"]) for p in read_boundary(poly) if p["nFaces"] > 0]
    cells_before = int(max(_labels(os.path.join(poly, "owner")).max(),
                           _labels(os.path.join(poly, "neighbour")).max(initial=0))) + 1
    seconds = {}
    t0 = time.perf_counter()
    progress("polyhedral dual: polyDualMesh", 0.1)
    _run(f"polyDualMesh {feature_angle:g} -overwrite", case, "log.polyDualMesh", timeout)
    one_line_faces(os.path.join(poly, "faces"))
    seconds["polyDualMesh"] = round(time.perf_counter() - t0, 3)
    progress("polyhedral dual: checkMesh", 0.7)
    t0 = time.perf_counter()
    check = parse_checkmesh(_run("checkMesh -noFunctionObjects", case, "log.checkMesh", timeout))
    seconds["checkMesh"] = round(time.perf_counter() - t0, 3)
    shutil.rmtree(os.path.join(poly, "sets"), ignore_errors=True)  # checkMesh's sets of the faces it flags
    after = [(p["name"], p["type"]) for p in read_boundary(poly) if p["nFaces"] > 0]
    if after != before:
        raise CitySeamError(f"[mesh] cells = \"poly\": polyDualMesh changed the patches from {before} to {after}")
    if not check.get("cells"):
        raise CitySeamError(f"[mesh] cells = \"poly\": checkMesh gave no cell count (see {case}/log.checkMesh)")
    return {"cells_before": cells_before, "check": check, "seconds": seconds, "feature_angle_deg": float(feature_angle)}


def attach_dual(vm, cfg_mesh: dict, progress=no_progress, timeout: float = 7200) -> PolyMesh:
    """The polyhedral dual of the tetrahedral mesh ``vm``, attached as ``vm.poly`` and returned.

    The dual lives in a temporary case (removed with the PolyMesh); its report (``vm.poly.report()``)
    gives the cells before and after and checkMesh's figures. cfg_mesh: the [mesh] section (only
    ``cells`` is read: "poly").
    """
    from cityseam.core.child import temp_prefix
    from cityseam.export.mesh import patch_words
    from cityseam.export.mesh.openfoam import write_minimal_system, write_polymesh

    if getattr(vm, "polymesh_dir", None) or getattr(vm, "tets", None) is None:
        raise CitySeamError(f"[mesh] cells = \"poly\": the polyhedral dual is made from tetrahedra, not from a "
                            f"{type(vm).__name__}")
    case = tempfile.mkdtemp(prefix=temp_prefix("child") + "polydual-")
    try:
        t0 = time.perf_counter()
        write_polymesh(vm, os.path.join(case, "constant", "polyMesh"))
        write_minimal_system(case)
        t_write = time.perf_counter() - t0
        got = dualize_case(case, progress=progress, timeout=timeout)
        got["seconds"]["write_tets"] = round(t_write, 3)
        poly = os.path.join(case, "constant", "polyMesh")
        patches = read_boundary(poly)
        word_of = dict(zip(patch_words(list(vm.patch_names)), vm.patch_names))
        names = [p["name"] for p in patches]
        pm = PolyMesh(case_dir=case, polymesh_dir=poly, patch_names=names,
                      patch_types={n: vm.patch_types.get(word_of.get(n, n), "patch") for n in names},
                      patch_faces={p["name"]: p["nFaces"] for p in patches}, check=got["check"],
                      info={"cells_before": got["cells_before"], "seconds": got["seconds"],
                            "feature_angle_deg": got["feature_angle_deg"]})
    except BaseException:
        shutil.rmtree(case, ignore_errors=True)
        raise
    pm._finalizer = weakref.finalize(pm, shutil.rmtree, case, True)
    vm.poly = pm
    progress("polyhedral dual: done", 1.0)
    return pm


def write_openfoam_poly(pm: PolyMesh, outdir: str, name: str) -> list[str]:
    """``outdir/<name>_openfoam/``: the dual's constant/polyMesh, a minimal system/, <name>.foam and the logs
    of polyDualMesh and checkMesh (the "openfoam" format of a poly run)."""
    from cityseam.export.mesh.openfoam import write_minimal_system

    dest = os.path.join(outdir, f"{name}_openfoam")
    with atomic_dir(dest) as tmp:
        shutil.copytree(pm.polymesh_dir, os.path.join(tmp, "constant", "polyMesh"))
        write_minimal_system(tmp)
        for log in ("log.polyDualMesh", "log.checkMesh"):
            src = os.path.join(pm.case_dir, log)
            if os.path.exists(src):
                shutil.copy2(src, os.path.join(tmp, log))
        with atomic_open(os.path.join(tmp, f"{name}.foam"), "w") as fh:
            fh.write("")
    return [dest]
