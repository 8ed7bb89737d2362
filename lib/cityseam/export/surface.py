"""Writing a :class:`~cityseam.core.model.Surface`: ASCII STL, OBJ and VTU, each atomically.

STL: one named ``solid`` per patch group. ``groups="kind"`` (default) writes two solids,
``terrain`` and ``buildings``; ``groups="patch"`` one solid per patch name (for snappyHexMesh
style workflows). OBJ: one ``g`` group per patch. VTU: triangles with the cell data ``patch``
(int) and ``qt`` (triangle quality), the patch names in the field data.

Coordinates are written in the local frame (metres); ``offset`` (3,) is added first when the
caller wants projected CRS coordinates.
"""
from __future__ import annotations

import os
from collections.abc import Callable
from typing import Optional

import numpy as np

from cityseam.core.io_util import atomic_open, atomic_path
from cityseam.core.model import Surface
from cityseam.core.registry import Registry

Writer = Callable[..., str]
SURFACE_FORMATS = Registry("surface format")
"""Surface formats: name (also the file extension) -> ``func(surface, path, offset=None) -> path``."""


def _points(surface: Surface, offset) -> np.ndarray:
    v = np.asarray(surface.vertices, dtype=float)
    return v + np.asarray(offset, dtype=float) if offset is not None else v


def _groups(surface: Surface, groups: str) -> list[tuple[str, np.ndarray]]:
    """[(solid name, triangle indices)] in a stable order."""
    patch = np.asarray(surface.patch)
    if groups == "patch":
        return [(name, np.flatnonzero(patch == i)) for i, name in enumerate(surface.patch_names)
                if np.any(patch == i)]
    out = [("terrain", np.flatnonzero(patch == 0)), ("buildings", np.flatnonzero(patch != 0))]
    return [(n, idx) for n, idx in out if len(idx)]


def _write_rows(fh, fmt: str, rows: np.ndarray, chunk: int = 20000) -> None:
    """fh.write(fmt % row) for every row, formatted a chunk at a time (one % per chunk: the same
    text as row by row, several times faster)."""
    for i in range(0, len(rows), chunk):
        block = rows[i:i + chunk]
        fh.write((fmt * len(block)) % tuple(block.ravel().tolist()))


def write_stl(surface: Surface, path: str, groups: str = "kind", offset=None) -> str:
    """ASCII STL with one named solid per group ("kind": terrain, buildings | "patch")."""
    V = _points(surface, offset)
    F = np.asarray(surface.faces, dtype=np.int64)
    with atomic_open(path, "w") as fh:
        for name, idx in _groups(surface, groups):
            a, b, c = V[F[idx, 0]], V[F[idx, 1]], V[F[idx, 2]]
            n = np.cross(b - a, c - a)
            ln = np.linalg.norm(n, axis=1)
            n = n / np.where(ln > 0, ln, 1.0)[:, None]
            fh.write(f"solid {name}\n")
            block = np.concatenate([n, a, b, c], axis=1)
            _write_rows(fh, "facet normal %.6e %.6e %.6e\n outer loop\n  vertex %.9g %.9g %.9g\n"
                            "  vertex %.9g %.9g %.9g\n  vertex %.9g %.9g %.9g\n endloop\nendfacet\n", block)
            fh.write(f"endsolid {name}\n")
    return path


def write_obj(surface: Surface, path: str, offset=None) -> str:
    """Wavefront OBJ: all vertices, then one ``g <patch name>`` group of faces per patch."""
    V = _points(surface, offset)
    F = np.asarray(surface.faces, dtype=np.int64) + 1
    patch = np.asarray(surface.patch)
    with atomic_open(path, "w") as fh:
        fh.write(f"# CitySeam surface: {len(V)} vertices, {len(F)} triangles\n")
        _write_rows(fh, "v %.9g %.9g %.9g\n", V)
        for i, name in enumerate(surface.patch_names):
            idx = np.flatnonzero(patch == i)
            if not len(idx):
                continue
            fh.write(f"g {name}\n")
            _write_rows(fh, "f %d %d %d\n", F[idx])
    return path


def write_vtu(surface: Surface, path: str, offset=None) -> str:
    """VTK unstructured grid (XML) of the triangles with cell data ``patch`` and ``qt``."""
    import meshio

    from cityseam.core.geometry import triangle_quality

    V = _points(surface, offset)
    F = np.asarray(surface.faces, dtype=np.int64)
    qt = triangle_quality(np.asarray(surface.vertices, float), F)
    mesh = meshio.Mesh(V, [("triangle", F)],
                       cell_data={"patch": [np.asarray(surface.patch, dtype=np.int32)], "qt": [qt]})
    with atomic_path(path) as tmp:
        meshio.write(tmp, mesh, file_format="vtu")
    # patch names beside the file, for readers that want them (VTU field data is not portable)
    with atomic_open(os.path.splitext(path)[0] + ".patches.txt", "w") as fh:
        fh.writelines(f"{i} {name}\n" for i, name in enumerate(surface.patch_names))
    return path


def write_step(surface: Surface, path: str, offset=None, frame=None, name: str = "site") -> str:
    """surface.step: the terrain as a shell "terrain" and each building a named solid (the form
    Fluent, CFX and STAR-CCM+ users import to build their own enclosure), in the local frame (the
    frame is recorded in the file; ``offset`` is not applied: STEP keeps the local metres). Written by
    FreeCAD's OpenCASCADE in a child process (:func:`cityseam.export.step_brep.write_surface_step`)."""
    from cityseam.core.model import Frame
    from cityseam.export.step_brep import write_surface_step_in_child

    write_surface_step_in_child(surface, path, frame if frame is not None else Frame("", "local", (0.0, 0.0)), name)
    return path


SURFACE_FORMATS.register("stl", write_stl)
SURFACE_FORMATS.register("obj", write_obj)
SURFACE_FORMATS.register("vtu", write_vtu)
SURFACE_FORMATS.register("step", write_step, frame=True)  # on request: OpenCASCADE in a child process


def write_surface(surface: Surface, outdir: str, formats=("stl", "obj", "vtu"), stem: str = "surface",
                  offset: Optional[np.ndarray] = None, frame=None, name: str = "site") -> list[str]:
    """Write DIR/<stem>.<fmt> for every format; returns the paths written.

    frame (core.model.Frame) and name: recorded by the writers that keep them (step).
    Raises RegistryError (a CitySeamError and KeyError) for an unknown format, before writing anything.
    """
    writers = [(fmt, SURFACE_FORMATS.lookup(fmt)) for fmt in formats]
    paths = []
    for fmt, write in writers:
        extra = {"frame": frame, "name": name} if SURFACE_FORMATS.meta(fmt).get("frame") else {}
        paths.append(write(surface, os.path.join(outdir, f"{stem}.{fmt}"), offset=offset, **extra))
    return paths


def read_stl_ascii(path: str) -> dict[str, np.ndarray]:
    """{solid name: (m,3,3) triangle corner coordinates} of an ASCII STL (for tests and tools)."""
    solids: dict[str, list] = {}
    name, cur, tri = None, None, []
    with open(path) as fh:
        for line in fh:
            w = line.split()
            if not w:
                continue
            if w[0] == "solid":
                name = w[1] if len(w) > 1 else ""
                cur = solids.setdefault(name, [])
            elif w[0] == "vertex":
                tri.append([float(x) for x in w[1:4]])
                if len(tri) == 3:
                    cur.append(tri)
                    tri = []
    return {k: np.array(v, dtype=float).reshape(-1, 3, 3) for k, v in solids.items()}
