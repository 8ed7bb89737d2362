"""Volume-mesh exports through a registry of writers, each keeping the patch names and types.

Stage: ... -> volume mesh -> **export**. ``write_mesh(vm, outdir, formats, frame, name)`` calls one
writer per format, from :data:`MESH_FORMATS`; a writer is ``fn(vm, outdir, frame, name) -> list[str]``
(the paths it wrote, every file through :mod:`cityseam.core.io_util`). Add one with
``MESH_FORMATS.register(fmt, fn)`` (or a ``"module:function"`` reference, imported when first used).

Formats: openfoam (constant/polyMesh with a minimal case around it), fluent (ASCII .msh, one named
face zone per patch), gmsh (2.2 ASCII with $PhysicalNames), vtu (patch and cell data), stl
(multi-solid ASCII, one solid per patch, and binary), step (the fluid domain through FreeCAD in
its own child process), vol (Netgen, in a child process).
"""
from __future__ import annotations

import os
import re
from collections.abc import Callable

from cityseam.core.model import CitySeamError
from cityseam.core.registry import Registry

Writer = Callable[..., list]
MESH_FORMATS = Registry("mesh export format")
"""[mesh] formats: name -> writer, each a reference into its module (imported only when asked for)."""
MESH_FORMATS.register("openfoam", "cityseam.export.mesh.openfoam:write_openfoam")
MESH_FORMATS.register("fluent", "cityseam.export.mesh.fluent:write_fluent")
MESH_FORMATS.register("gmsh", "cityseam.export.mesh.gmsh:write_gmsh")
MESH_FORMATS.register("vtu", "cityseam.export.mesh.vtu:write_vtu")
MESH_FORMATS.register("stl", "cityseam.export.mesh.stl:write_stl")
MESH_FORMATS.register("step", "cityseam.export.mesh.step:write_step")
MESH_FORMATS.register("vol", "cityseam.export.mesh.netgen_vol:write_vol")


def format_rows(rows, fmt, chunk: int = 65536):
    """The text of ``rows`` (k, c) as np.savetxt writes it (fmt: one printf format for every column,
    or one per column; fields joined by a space, one line per row), yielded in chunks. One
    %-formatting per chunk instead of one per row: the same text as np.savetxt, several times faster."""
    import numpy as np

    rows = np.asarray(rows)
    if rows.ndim == 1:
        rows = rows[:, None]
    if isinstance(fmt, str):
        fmt = fmt if fmt.count("%") == rows.shape[1] else " ".join([fmt] * rows.shape[1])
    else:
        fmt = " ".join(fmt)
    line = fmt + "\n"
    for i in range(0, len(rows), chunk):
        part = rows[i:i + chunk]
        yield (line * len(part)) % tuple(part.ravel().tolist())


def rows_text(rows, fmt) -> str:
    """format_rows as one string."""
    return "".join(format_rows(rows, fmt))


def foam_word(name: str) -> str:
    """A valid OpenFOAM word (also a safe STL solid / Fluent zone name): letters, digits, _ . - only."""
    w = re.sub(r"[^A-Za-z0-9_.\-]", "_", name)
    if not w or not w[0].isalpha():
        w = "p_" + w
    return w


def patch_words(names: list[str]) -> list[str]:
    """foam_word of every patch name, made unique."""
    out: list[str] = []
    for n in names:
        w = foam_word(n)
        base, k = w, 1
        while w in out:
            k += 1
            w = f"{base}_{k}"
        out.append(w)
    return out


def write_mesh(vm, outdir: str, formats: list[str], frame, name: str) -> list[str]:
    """Write ``vm`` in every format of ``formats`` into ``outdir``; return the paths written."""
    if getattr(vm, "polymesh_dir", None):  # a snappy FoamMesh: its own writers (OpenFOAM's converters)
        from cityseam.volume.snappy import write_formats

        paths = write_formats(vm, outdir, formats, name)
        if frame is not None and paths:
            paths.append(write_frame_json(vm, os.path.join(outdir, f"{name}_mesh.frame.json"), frame, paths))
        return paths
    unknown = [f for f in formats if f not in MESH_FORMATS]
    if unknown:
        raise CitySeamError(f"[mesh] formats: unknown {unknown}; allowed: {sorted(MESH_FORMATS.names())}")
    writers = [MESH_FORMATS.lookup(fmt) for fmt in formats]
    paths: list[str] = []
    for write in writers:
        paths += write(vm, outdir, frame, name)
    if frame is not None and paths:
        paths.append(write_frame_json(vm, os.path.join(outdir, f"{name}_mesh.frame.json"), frame, paths))
    return paths


def write_frame_json(vm, path: str, frame, files: list[str]) -> str:
    """The sidecar saying which frame the mesh coordinates are in, with the patch names and types."""
    import json

    from cityseam.core.io_util import atomic_open

    with atomic_open(path, "w", encoding="utf-8", newline="\n") as fh:
        json.dump({"units": "m", "frame": frame.to_dict(), "crs_wkt": frame.crs_wkt,
                   "note": "coordinates are local: x = X - origin[0], y = Y - origin[1] in the CRS; z as in the CRS",
                   "patches": [{"name": n, "type": vm.patch_types.get(n)} for n in vm.patch_names],
                   "files": sorted(os.path.relpath(p, os.path.dirname(path)) for p in files)},
                  fh, indent=1, sort_keys=True)
        fh.write("\n")
    return path
