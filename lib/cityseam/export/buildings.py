"""Building exports: STEP, ASCII STL, binary STL, OBJ and BREP, through one registry.

Every file is in metres, in the *local frame* (projected CRS coordinates minus
:attr:`Frame.origin`), written atomically (io_util), and byte-for-byte deterministic for the same
buildings. The frame (CRS and origin shift) is stated where the format allows it: a comment in
OBJ, the 80-byte header of binary STL, FILE_DESCRIPTION in STEP, and ``<name>_buildings.frame.json``
beside them (ASCII STL has no comment syntax; its ``solid`` lines carry only the building id so
that OpenFOAM and other readers get clean patch names).

Files (``name`` is the site name):
  step        <name>_buildings.step       one product per building named by its id (a solid, or a
                                          compound when the union has several separate solids)
  stl         <name>_buildings.stl        ASCII, one ``solid <id>`` ... ``endsolid <id>`` per building
  stl_binary  <name>_buildings_binary.stl binary (float32), all buildings
  obj         <name>_buildings.obj        one ``g <id>`` group per building
  brep        <name>_buildings.brep       OpenCASCADE native, one compound of all buildings
An exporter is ``fn(buildings, path, frame, name) -> None``; add one with
``BUILDING_FORMATS.register(fmt, fn, file_name="{name}_buildings.{fmt}")``.
"""
from __future__ import annotations

import contextvars
import json
import logging
import os
import re
import time
from collections.abc import Callable

import numpy as np

from cityseam.core.io_util import atomic_open, atomic_path
from cityseam.core.model import Building, CitySeamError, Frame, no_progress
from cityseam.core.registry import Registry

__all__ = ["BUILDING_FORMATS", "write_buildings", "building_triangles",
           "building_solid", "frame_line"]

log = logging.getLogger(__name__)

Exporter = Callable[[list, str, Frame, str], None]
BUILDING_FORMATS = Registry("building export format")
"""[output] formats: name -> exporter, with meta ``file_name`` (a pattern with {name}, the site name, and {fmt})."""
STEP_TIMESTAMP = "1970-01-01T00:00:00"  # fixed, so the same buildings give the same bytes


def frame_line(frame: Frame) -> str:
    """One ASCII line stating the units and the local frame, e.g. for file headers."""
    ox, oy = frame.origin
    crs = frame.crs_name or "unknown CRS"
    if frame.epsg:
        crs = f"{crs} (EPSG:{frame.epsg})" if f"{frame.epsg}" not in crs else crs
    text = f"CitySeam buildings, metres, local frame: x = X - {ox!r}, y = Y - {oy!r} in {crs}"
    return text.encode("ascii", "replace").decode("ascii")


def _safe_id(bid: str) -> str:
    """A building id usable as an STL solid / OBJ group name: no whitespace, ASCII."""
    s = re.sub(r"\s+", "_", str(bid).strip()) or "building"
    return s.encode("ascii", "replace").decode("ascii")


# set by write_buildings while it runs: {id(building): (building, vertices, triangles)}, so that the
# formats of one call triangulate each building once (the triangulation costs more than the writing)
_MEMO: contextvars.ContextVar = contextvars.ContextVar("cityseam_building_triangles", default=None)


def building_triangles(b: Building) -> tuple[np.ndarray, np.ndarray]:
    """All shells of a building as one triangle mesh: vertices (n,3) float64, triangles (m,3) int64.

    Shells are concatenated in order (vertex indices offset); triangles are outward oriented, with
    no zero-area triangles (solids.polyhedron_triangles).
    """
    memo = _MEMO.get()
    if memo is not None:
        hit = memo.get(id(b))
        if hit is not None and hit[0] is b:
            return hit[1], hit[2]
        v, t = _building_triangles(b)
        memo[id(b)] = (b, v, t)
        return v, t
    return _building_triangles(b)


def _building_triangles(b: Building) -> tuple[np.ndarray, np.ndarray]:
    from cityseam.union.solids import polyhedron_triangles

    verts, tris, off = [], [], 0
    for poly in b.polyhedra:
        t = polyhedron_triangles(poly)
        verts.append(np.asarray(poly.vertices, dtype=np.float64))
        tris.append(t + off)
        off += len(poly.vertices)
    if not verts:
        return np.zeros((0, 3), np.float64), np.zeros((0, 3), np.int64)
    return np.concatenate(verts), np.concatenate(tris).astype(np.int64)


def building_solid(b: Building):
    """The building as an OCC shape: its .shape, else a Solid (or Compound) built from its polyhedra.

    A shell that OpenCASCADE does not accept as a solid is exported as its faces (a Compound of
    planar faces), with a logged warning, rather than lost from the file.
    """
    if b.shape is not None:
        return b.shape
    from cityseam.core.occ import part
    from cityseam.union.solids import polyhedron_faces, polyhedron_to_solid

    Part = part()
    shapes = []
    for k, p in enumerate(b.polyhedra):
        try:
            shapes.append(polyhedron_to_solid(p))
        except CitySeamError as exc:
            log.warning("building %s, shell %d: exported as faces, not a solid: %s", b.bid, k, exc)
            shapes.append(Part.Compound(polyhedron_faces(p)))
    if not shapes:
        raise CitySeamError(f"building {b.bid}: no shells to export")
    return shapes[0] if len(shapes) == 1 else Part.Compound(shapes)


def _normals(v: np.ndarray, t: np.ndarray) -> np.ndarray:
    n = np.cross(v[t[:, 1]] - v[t[:, 0]], v[t[:, 2]] - v[t[:, 0]])
    length = np.linalg.norm(n, axis=1, keepdims=True)
    return np.divide(n, length, out=np.zeros_like(n), where=length > 0)


def _fmt(x: float) -> str:
    """Shortest exact decimal of a float (round-trips; deterministic)."""
    return repr(float(x))


STL_FACET = ("  facet normal %.9g %.9g %.9g\n    outer loop\n      vertex %r %r %r\n      vertex %r %r %r\n"
             "      vertex %r %r %r\n    endloop\n  endfacet\n")  # %r of a float: its shortest round-trip repr


def _batches(buildings: list[Building], triangles: int = 1 << 16):
    """The buildings in runs of about ``triangles`` triangles: [(building, vertices, triangles)] each,
    so that a writer formats many small buildings with one %-operation (linear, bounded memory)."""
    batch, count = [], 0
    for b in buildings:
        v, t = building_triangles(b)
        batch.append((b, v, t))
        count += len(t)
        if count >= triangles:
            yield batch
            batch, count = [], 0
    if batch:
        yield batch


def write_stl_ascii(buildings: list[Building], path: str, frame: Frame, name: str) -> None:
    """ASCII STL: one ``solid <id>`` per building, exact (shortest round-trip) coordinates."""
    with atomic_open(path, "w", encoding="ascii", newline="\n") as fh:
        for batch in _batches(buildings):
            fmt, values = [], []
            for b, v, t in batch:
                sid = _safe_id(b.bid).replace("%", "%%")
                fmt.append(f"solid {sid}\n" + STL_FACET * len(t) + f"endsolid {sid}\n")
                values.append(np.concatenate([_normals(v, t), v[t].reshape(-1, 9)], axis=1).ravel())
            fh.write("".join(fmt) % tuple(np.concatenate(values).tolist()))


STL_RECORD = np.dtype([("normal", "<f4", (3,)), ("v", "<f4", (3, 3)), ("attr", "<u2")])


def write_stl_binary(buildings: list[Building], path: str, frame: Frame, name: str) -> None:
    """Binary STL (float32 little-endian) of all buildings; the 80-byte header states the frame.

    Streamed a batch of buildings at a time; the triangle count in the header is written last."""
    ox, oy = frame.origin
    crs = f"EPSG:{frame.epsg}" if frame.epsg else (frame.crs_name or "unknown CRS")
    header = f"CitySeam m, local x=X-{ox!r} y=Y-{oy!r} {crs}".encode("ascii", "replace")
    if len(header) > 80:
        header = f"CitySeam m, local frame: see {name}_buildings.frame.json".encode("ascii", "replace")
    header = header[:80].ljust(80, b" ")  # never starts with "solid"
    count = 0
    with atomic_open(path, "wb") as fh:
        fh.write(header)
        fh.write(np.uint32(0).tobytes())
        for batch in _batches(buildings):
            v = np.concatenate([v[t] for _, v, t in batch])
            r = np.zeros(len(v), dtype=STL_RECORD)
            r["normal"] = np.concatenate([_normals(v, t) for _, v, t in batch])
            r["v"] = v
            fh.write(r.tobytes())
            count += len(r)
        if count >= 2 ** 32:
            raise CitySeamError(f"{path}: {count} triangles, more than binary STL's 32-bit count can hold")
        fh.seek(80)
        fh.write(np.uint32(count).tobytes())


def write_obj(buildings: list[Building], path: str, frame: Frame, name: str) -> None:
    """Wavefront OBJ: a comment header with the frame, then one ``g <id>`` group per building."""
    with atomic_open(path, "w", encoding="ascii", newline="\n") as fh:
        fh.write(f"# {frame_line(frame)}\n# site: {_safe_id(name)}; {len(buildings)} buildings; "
                 f"triangles outward oriented (counter-clockwise seen from outside)\n")
        off = 1
        for batch in _batches(buildings):
            fmt, values = [], []
            for b, v, t in batch:
                fmt.append(f"g {_safe_id(b.bid)}\n".replace("%", "%%") + "v %r %r %r\n" * len(v)
                           + "f %d %d %d\n" * len(t))
                values += v.ravel().tolist()
                values += (t + off).ravel().tolist()
                off += len(v)
            fh.write("".join(fmt) % tuple(values))


def write_brep(buildings: list[Building], path: str, frame: Frame, name: str) -> None:
    """OpenCASCADE BREP: one compound of all building shapes (in building order)."""
    from cityseam.core.occ import part

    comp = part().Compound([building_solid(b) for b in buildings])
    with atomic_path(path) as tmp:
        comp.exportBrep(tmp)


def _step_string(s: str) -> str:
    """An ISO 10303-21 string body: ASCII, apostrophes doubled, backslashes doubled."""
    s = s.encode("ascii", "replace").decode("ascii")
    return s.replace("\\", "\\\\").replace("'", "''")


_LENGTH_UNIT = re.compile(r"\(\s*LENGTH_UNIT\(\)\s*NAMED_UNIT\(\*\)\s*SI_UNIT\(([^,]*),\.METRE\.\)\s*\)")


def _finish_step(text: str, frame: Frame, name: str, doc_name: str, root: str = "buildings") -> str:
    """Declare metres, fix the time stamp and occurrence ids, name the root product
    ``<name>_<root>``, state the frame."""
    units = set(_LENGTH_UNIT.findall(text))
    if units != {".MILLI."}:
        raise CitySeamError(f"STEP export: expected OpenCASCADE to write millimetres (FreeCAD's default STEP unit), "
                            f"found length units {sorted(units) or 'none'}; set FreeCAD's STEP export unit "
                            f"(Preferences > Import-Export > STEP) to millimetre")
    text = _LENGTH_UNIT.sub("( LENGTH_UNIT() NAMED_UNIT(*) SI_UNIT($,.METRE.) )", text)
    # OCC numbers assembly occurrences with a per-process counter: renumber them from 1
    counter = iter(range(1, 1 << 62))
    text = re.sub(r"NEXT_ASSEMBLY_USAGE_OCCURRENCE\('\d+'",
                  lambda m: f"NEXT_ASSEMBLY_USAGE_OCCURRENCE('{next(counter)}'", text)
    root = _step_string(f"{name}_{root}")
    text = text.replace(f"PRODUCT('{doc_name}','{doc_name}'", f"PRODUCT('{root}','{root}'", 1)
    head, sep, body = text.partition("DATA;")
    head = re.sub(r"FILE_DESCRIPTION\(\(.*?\),\s*'2;1'\);",
                  lambda m: f"FILE_DESCRIPTION(('{_step_string(frame_line(frame))}'),'2;1');", head, count=1,
                  flags=re.S)
    head = re.sub(r"FILE_NAME\('(?:[^']|'')*',\s*'[^']*'",
                  lambda m: f"FILE_NAME('{root}','{STEP_TIMESTAMP}'", head, count=1, flags=re.S)
    return head + sep + body


def write_step(buildings: list[Building], path: str, frame: Frame, name: str) -> None:
    """STEP AP214: one product per building named by its id, in metres.

    Written through FreeCAD's Import module from a temporary hidden document (object labels become
    the product names). FreeCAD's internal unit is the millimetre and the building coordinates are
    metres, so the file OpenCASCADE writes says MILLI METRE over numbers that are metres: the
    unit declaration is rewritten to METRE (numbers untouched), the header time stamp fixed and
    the frame stated in FILE_DESCRIPTION.
    """
    from cityseam.core.occ import part

    part()
    write_named_step([(str(b.bid), building_solid(b)) for b in buildings], path, frame, name, "buildings")


def write_named_step(bodies: list, path: str, frame: Frame, name: str, root: str) -> None:
    """STEP AP214 of named OpenCASCADE shapes: ``bodies`` [(label, shape)], one product per body named
    by its label under the root product ``<name>_<root>``, in metres (see :func:`write_step`)."""
    from cityseam.core.occ import app

    App = app()
    import Import

    doc = App.newDocument("CitySeamStepExport", "CitySeamStepExport", True, True)
    try:
        objs = []
        for k, (label, shape) in enumerate(bodies):
            o = doc.addObject("Part::Feature", f"B{k}")
            o.Shape = shape
            o.Label = str(label)
            objs.append(o)
        with atomic_path(path) as tmp:
            Import.export(objs, tmp)
            with open(tmp, encoding="latin-1") as fh:
                text = fh.read()
            text = _finish_step(text, frame, name, doc.Name, root)
            with open(tmp, "w", encoding="latin-1", newline="\n") as fh:
                fh.write(text)
    finally:
        App.closeDocument(doc.Name)


def write_frame_json(buildings: list[Building], path: str, frame: Frame, files: dict) -> None:
    with atomic_open(path, "w", encoding="utf-8", newline="\n") as fh:
        json.dump({"units": "m", "frame": frame.to_dict(), "crs_wkt": frame.crs_wkt,
                   "note": "coordinates are local: x = X - origin[0], y = Y - origin[1] in the CRS; z above ground",
                   "buildings": len(buildings), "files": files}, fh, indent=1, sort_keys=True)
        fh.write("\n")


BUILDING_FORMATS.register("step", write_step, file_name="{name}_buildings.step")
BUILDING_FORMATS.register("stl", write_stl_ascii, file_name="{name}_buildings.stl")
BUILDING_FORMATS.register("stl_binary", write_stl_binary, file_name="{name}_buildings_binary.stl")
BUILDING_FORMATS.register("obj", write_obj, file_name="{name}_buildings.obj")
BUILDING_FORMATS.register("brep", write_brep, file_name="{name}_buildings.brep")


def write_buildings(buildings: list[Building], outdir: str, formats: list[str], frame: Frame, name: str,
                    progress=no_progress) -> list[str]:
    """Write ``buildings`` in each of ``formats`` into ``outdir``; return the written paths.

    progress(message, fraction): called before and after each file, with its size. Each building is
    triangulated once for all the formats of the call.

    Also writes ``<name>_buildings.frame.json`` (units, CRS, origin, file list) when any format is
    asked for. Raises CitySeamError for an unknown format or an empty building list (before
    writing anything).
    """
    unknown = [f for f in formats if f not in BUILDING_FORMATS]
    if unknown:
        raise CitySeamError(f"unknown building export format(s) {unknown}; "
                            f"available: {sorted(BUILDING_FORMATS.names())}")
    writers = {fmt: BUILDING_FORMATS.lookup(fmt) for fmt in formats}
    if formats and not buildings:
        raise CitySeamError(f"no buildings to export to {outdir} (every footprint was rejected or none was given)")
    stem = name or "site"  # the file names keep it as it is ([project] name is checked to be a file-name stem)
    name = _safe_id(stem)  # inside the files: ASCII, no whitespace
    os.makedirs(outdir, exist_ok=True)
    paths, files = [], {}
    unique = list(dict.fromkeys(formats))  # keep the order, drop repeats
    token = _MEMO.set({})
    try:
        for k, fmt in enumerate(unique):
            path = os.path.join(outdir, BUILDING_FORMATS.meta(fmt).get("file_name", "{name}_buildings.{fmt}")
                                .format(name=stem, fmt=fmt))
            progress(f"export: {os.path.basename(path)} ({len(buildings):,} buildings)", k / len(unique))
            t0 = time.perf_counter()
            writers[fmt](buildings, path, frame, name)
            dt = time.perf_counter() - t0
            size = os.path.getsize(path) / 1e6
            progress(f"export: {os.path.basename(path)} {size:,.1f} MB in {dt:.1f} s", (k + 1) / len(unique))
            paths.append(path)
            files[fmt] = os.path.basename(path)
    finally:
        _MEMO.reset(token)
    if paths:
        side = os.path.join(outdir, f"{stem}_buildings.frame.json")
        write_frame_json(buildings, side, frame, files)
        paths.append(side)
    return paths
