"""Writing a :class:`~cityseam.core.model.Surface`: binary STL, ASCII STL, OBJ, VTU and STEP, each atomically.

Binary STL (``surface_binary.stl``, the default with VTU): float32 little-endian records, the
attribute word 0 on terrain triangles and 1 on building triangles; the 80-byte header states the
frame. ASCII STL (``surface.stl``): one named ``solid`` per patch group. ``groups="kind"``
(default) writes two solids, ``terrain`` and ``buildings``; ``groups="patch"`` one solid per patch
name (for snappyHexMesh style workflows). OBJ: one ``g`` group per patch. VTU (XML, raw appended
binary): triangles with the cell data ``patch`` (int32) and ``qt`` (triangle quality, float64),
the patch names beside it in ``<stem>.patches.txt``. STEP on request (OpenCASCADE in a child).

Every writer streams: it formats and writes ``chunk`` triangles (or vertices) at a time, so its
time is linear in the surface's size and its memory bounded by the chunk, not the surface. Vertex
indices are written as int32 where they fit (fewer than 2^31 vertices).

Coordinates are written in the local frame (metres); ``offset`` (3,) is added first when the
caller wants projected CRS coordinates (binary STL keeps float32: about 0.5 m steps at UTM
northings, so keep the local frame there).
"""
from __future__ import annotations

import os
from collections.abc import Callable
from typing import Optional

import numpy as np

from cityseam.core.io_util import atomic_open
from cityseam.core.model import CitySeamError, Surface, no_progress
from cityseam.core.registry import Registry

Writer = Callable[..., str]
SURFACE_FORMATS = Registry("surface format")
"""Surface formats: name -> ``func(surface, path, offset=None) -> path``, with meta ``file_name`` (the
file's name pattern, {stem} the surface's stem) and ``frame`` (the writer takes frame= and name=)."""
DEFAULT_FORMATS = ("stl_binary", "vtu")
CHUNK = 1 << 17  # triangles (or vertices) formatted per write: a bounded working set on any size
STL_RECORD = np.dtype([("normal", "<f4", (3,)), ("v", "<f4", (3, 3)), ("attr", "<u2")])


def _index_dtype(n_vertices: int):
    """int32 when vertex indices fit in it (half the memory and bandwidth of int64), else int64."""
    return np.int32 if n_vertices < 2 ** 31 else np.int64


def _corners(V: np.ndarray, F: np.ndarray, offset) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The corners (k,3) each of triangles F (k,3), with ``offset`` added (the same bits as adding it
    to all of V first)."""
    a, b, c = V[F[:, 0]], V[F[:, 1]], V[F[:, 2]]
    if offset is not None:
        off = np.asarray(offset, dtype=float)
        a, b, c = a + off, b + off, c + off
    return a, b, c


def _unit_normals(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
    """(k,3) unit normals of triangles with corners a, b, c (zero for degenerate ones)."""
    n = np.cross(b - a, c - a)
    ln = np.linalg.norm(n, axis=1)
    return n / np.where(ln > 0, ln, 1.0)[:, None]


def _groups(surface: Surface, groups: str) -> list[tuple[str, np.ndarray]]:
    """[(solid name, triangle indices in surface order)] in a stable order, empty groups left out.

    "patch": one group per patch name, from one stable sort of the patch ids (linear in the
    triangles however many patches there are); "kind": terrain (patch 0) and buildings."""
    patch = np.asarray(surface.patch)
    if groups == "patch":
        order = np.argsort(patch, kind="stable")
        counts = np.bincount(patch, minlength=len(surface.patch_names)) if len(patch) else \
            np.zeros(len(surface.patch_names), np.int64)
        ends = np.cumsum(counts)
        return [(name, order[end - k:end]) for name, k, end in zip(surface.patch_names, counts, ends) if k]
    out = [("terrain", np.flatnonzero(patch == 0)), ("buildings", np.flatnonzero(patch != 0))]
    return [(n, idx) for n, idx in out if len(idx)]


def _write_rows(fh, fmt: str, rows: np.ndarray, chunk: int = 20000) -> None:
    """fh.write(fmt % row) for every row, formatted a chunk at a time (one % per chunk: the same
    text as row by row, several times faster)."""
    for i in range(0, len(rows), chunk):
        block = rows[i:i + chunk]
        fh.write((fmt * len(block)) % tuple(block.ravel().tolist()))


STL_FACET = ("facet normal %.6e %.6e %.6e\n outer loop\n  vertex %.9g %.9g %.9g\n"
             "  vertex %.9g %.9g %.9g\n  vertex %.9g %.9g %.9g\n endloop\nendfacet\n")


def write_stl(surface: Surface, path: str, groups: str = "kind", offset=None, chunk: int = CHUNK) -> str:
    """ASCII STL with one named solid per group ("kind": terrain, buildings | "patch")."""
    V = np.asarray(surface.vertices, dtype=float)
    F = np.asarray(surface.faces)
    with atomic_open(path, "w") as fh:
        for name, idx in _groups(surface, groups):
            fh.write(f"solid {name}\n")
            for s in range(0, len(idx), chunk):
                a, b, c = _corners(V, F[idx[s:s + chunk]], offset)
                _write_rows(fh, STL_FACET, np.concatenate([_unit_normals(a, b, c), a, b, c], axis=1))
            fh.write(f"endsolid {name}\n")
    return path


def stl_header(frame, what: str = "surface") -> bytes:
    """The 80-byte header of a binary STL: units and frame, never starting with "solid"."""
    if frame is None:
        text = f"CitySeam {what}, metres, local frame"
    else:
        ox, oy = frame.origin
        crs = f"EPSG:{frame.epsg}" if frame.epsg else (frame.crs_name or "unknown CRS")
        text = f"CitySeam {what} m, local x=X-{ox!r} y=Y-{oy!r} {crs}"
        if len(text) > 80:
            text = f"CitySeam {what}, metres, local frame (see report.json)"
    return text.encode("ascii", "replace")[:80].ljust(80, b" ")


def write_stl_binary(surface: Surface, path: str, offset=None, frame=None, name: str = "site",
                     chunk: int = CHUNK) -> str:
    """Binary STL (float32 little-endian, 50 bytes a triangle) of all triangles in surface order;
    the attribute word is 0 on terrain and 1 on building triangles; the header states the frame."""
    V = np.asarray(surface.vertices, dtype=float)
    F = np.asarray(surface.faces)
    patch = np.asarray(surface.patch)
    if len(F) >= 2 ** 32:
        raise CitySeamError(f"{path}: {len(F)} triangles, more than binary STL's 32-bit count can hold")
    with atomic_open(path, "wb") as fh:
        fh.write(stl_header(frame))
        fh.write(np.uint32(len(F)).tobytes())
        for s in range(0, len(F), chunk):
            a, b, c = _corners(V, F[s:s + chunk], offset)
            rec = np.empty(len(a), dtype=STL_RECORD)
            rec["normal"] = _unit_normals(a, b, c)
            rec["v"][:, 0], rec["v"][:, 1], rec["v"][:, 2] = a, b, c
            rec["attr"] = patch[s:s + chunk] != 0
            fh.write(rec.tobytes())
    return path


def read_stl_binary(path: str) -> tuple[bytes, np.ndarray]:
    """(header, records) of a binary STL: records a structured array of STL_RECORD (normal (3,),
    v (3,3) corners, attr), float32 (for tests and tools)."""
    with open(path, "rb") as fh:
        header = fh.read(80)
        n = int(np.frombuffer(fh.read(4), "<u4")[0])
        rec = np.fromfile(fh, dtype=STL_RECORD, count=n)
    if len(rec) != n:
        raise CitySeamError(f"{path}: binary STL says {n} triangles but holds {len(rec)}")
    return header, rec


def write_obj(surface: Surface, path: str, offset=None, chunk: int = CHUNK) -> str:
    """Wavefront OBJ: all vertices, then one ``g <patch name>`` group of faces per patch."""
    V = np.asarray(surface.vertices, dtype=float)
    F = np.asarray(surface.faces)
    idt = _index_dtype(len(V) + 1)
    off = None if offset is None else np.asarray(offset, dtype=float)
    with atomic_open(path, "w") as fh:
        fh.write(f"# CitySeam surface: {len(V)} vertices, {len(F)} triangles\n")
        for s in range(0, len(V), chunk):
            _write_rows(fh, "v %.9g %.9g %.9g\n", V[s:s + chunk] if off is None else V[s:s + chunk] + off)
        for name, idx in _groups(surface, "patch"):
            fh.write(f"g {name}\n")
            for s in range(0, len(idx), chunk):
                _write_rows(fh, "f %d %d %d\n", F[idx[s:s + chunk]].astype(idt) + 1)
    return path


def write_vtu(surface: Surface, path: str, offset=None, chunk: int = CHUNK) -> str:
    """VTK unstructured grid (XML, raw appended binary, little-endian, UInt64 block headers) of the
    triangles with cell data ``patch`` (int32) and ``qt`` (float64), streamed chunk by chunk; the
    patch names in ``<stem>.patches.txt`` beside it (VTU field data is not portable)."""
    from cityseam.core.geometry import triangle_quality

    V = np.asarray(surface.vertices, dtype=float)
    F = np.asarray(surface.faces)
    patch = np.asarray(surface.patch)
    n, m = len(V), len(F)
    idt = _index_dtype(max(n, 3 * m + 1))  # connectivity and offsets in one type
    itype = "Int32" if idt is np.int32 else "Int64"
    isz = np.dtype(idt).itemsize
    arrays = [("Points", "Float64", None, 3, 24 * n), ("Cells", itype, "connectivity", 1, 3 * isz * m),
              ("Cells", itype, "offsets", 1, isz * m), ("Cells", "UInt8", "types", 1, m),
              ("CellData", "Int32", "patch", 1, 4 * m), ("CellData", "Float64", "qt", 1, 8 * m)]
    xml, pos, section = [], 0, None
    for sec, typ, name, comps, size in arrays:
        if sec != section:
            if section:
                xml.append(f"   </{section}>")
            xml.append(f"   <{sec}>")
            section = sec
        label = (f' Name="{name}"' if name else "") + (f' NumberOfComponents="{comps}"' if comps > 1 else "")
        xml.append(f'    <DataArray type="{typ}"{label} format="appended" offset="{pos}"/>')
        pos += 8 + size
    xml.append(f"   </{section}>")
    head = ('<?xml version="1.0"?>\n<VTKFile type="UnstructuredGrid" version="1.0" byte_order="LittleEndian" '
            f'header_type="UInt64">\n <UnstructuredGrid>\n  <Piece NumberOfPoints="{n}" NumberOfCells="{m}">\n'
            + "\n".join(xml) + '\n  </Piece>\n </UnstructuredGrid>\n <AppendedData encoding="raw">\n_')
    off = None if offset is None else np.asarray(offset, dtype="<f8")

    def block(size: int) -> None:
        fh.write(np.uint64(size).astype("<u8").tobytes())

    with atomic_open(path, "wb") as fh:
        fh.write(head.encode("ascii"))
        block(24 * n)
        for s in range(0, n, chunk):
            p = V[s:s + chunk].astype("<f8")
            fh.write((p if off is None else p + off).tobytes())
        block(3 * isz * m)
        for s in range(0, m, chunk):
            fh.write(F[s:s + chunk].astype(idt).tobytes())
        block(isz * m)
        for s in range(0, m, chunk):
            fh.write((3 * np.arange(s + 1, min(s + chunk, m) + 1, dtype=idt)).tobytes())
        block(m)
        for s in range(0, m, chunk):
            fh.write(np.full(min(chunk, m - s), 5, np.uint8).tobytes())  # VTK_TRIANGLE
        block(4 * m)
        for s in range(0, m, chunk):
            fh.write(patch[s:s + chunk].astype("<i4").tobytes())
        block(8 * m)
        for s in range(0, m, chunk):
            fh.write(triangle_quality(V, F[s:s + chunk]).astype("<f8").tobytes())
        fh.write(b"\n </AppendedData>\n</VTKFile>\n")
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


SURFACE_FORMATS.register("stl", write_stl, file_name="{stem}.stl")  # ASCII, on request
SURFACE_FORMATS.register("stl_binary", write_stl_binary, frame=True, file_name="{stem}_binary.stl")
SURFACE_FORMATS.register("obj", write_obj, file_name="{stem}.obj")
SURFACE_FORMATS.register("vtu", write_vtu, file_name="{stem}.vtu")
SURFACE_FORMATS.register("step", write_step, frame=True, file_name="{stem}.step")  # OpenCASCADE in a child


def surface_file_name(fmt: str, stem: str = "surface") -> str:
    """The file name format ``fmt`` writes (surface_binary.stl for stl_binary, else <stem>.<fmt>)."""
    return SURFACE_FORMATS.meta(fmt).get("file_name", "{stem}.{fmt}").format(stem=stem, fmt=fmt)


def write_surface(surface: Surface, outdir: str, formats=DEFAULT_FORMATS, stem: str = "surface",
                  offset: Optional[np.ndarray] = None, frame=None, name: str = "site",
                  progress=no_progress) -> list[str]:
    """Write DIR/<file name> for every format (surface_file_name); returns the paths written.

    frame (core.model.Frame) and name: recorded by the writers that keep them (stl_binary, step).
    progress(message, fraction): called before each file and after it, with its size and rate.
    Raises RegistryError (a CitySeamError and KeyError) for an unknown format, before writing anything.
    """
    import time

    writers = [(fmt, SURFACE_FORMATS.lookup(fmt)) for fmt in formats]
    paths = []
    for k, (fmt, write) in enumerate(writers):
        extra = {"frame": frame, "name": name} if SURFACE_FORMATS.meta(fmt).get("frame") else {}
        fname = surface_file_name(fmt, stem)
        progress(f"export: {fname} ({len(surface.faces):,} triangles)", k / len(writers))
        t0 = time.perf_counter()
        paths.append(write(surface, os.path.join(outdir, fname), offset=offset, **extra))
        dt = time.perf_counter() - t0
        size = os.path.getsize(paths[-1]) / 1e6
        progress(f"export: {fname} {size:,.1f} MB in {dt:.1f} s ({size / max(dt, 1e-9):,.0f} MB/s)",
                 (k + 1) / len(writers))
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
