"""Footprint ingest: read any vector source into raw features in one projected, metric CRS.

Readers:

* ESRI shapefiles (``.shp``) through pyshp (``import shapefile``); the CRS comes from the ``.prj``.
  Rings are grouped into polygons by the shapefile convention (outer rings clockwise, holes
  counter-clockwise, each hole inside its outer ring); a ring that breaks it is re-oriented and
  the feature gets the note ``ring orientation fixed``. Shape i belongs to record i of the
  ``.dbf``; a record flagged deleted (``*``, as dBase tools and QGIS leave it) gives a feature
  with the note ``deleted in the .dbf`` (rejected by the footprints module). A missing or
  inconsistent ``.dbf`` (truncated, a record flag other than ``' '``/``'*'``, shape and record
  counts that differ) is an error. Text is decoded as the ``.cpg`` says; without one, as UTF-8
  when it is valid UTF-8, else as Windows-1252 with a warning. ``[footprints] layer`` must be
  empty or the file's own name (a shapefile has one layer).
* everything else through GDAL/OGR (GeoJSON, GeoPackage, FlatGeobuf, GML, KML, OSM PBF/XML, ...).
  RFC 7946 GeoJSON (lon/lat) defines an orientation too (outer counter-clockwise, holes clockwise)
  and is checked the same way; sources without a convention (GeoPackage, OSM, GeoJSON 2008 with a
  projected ``crs``) are re-oriented silently.
* OSM (``.osm``/``.osm.pbf``) with CitySeam's ``osmconf.ini`` (closed ``building:part`` ways are
  areas). Tags outside the fixed columns arrive in ``other_tags`` (hstore); they are parsed and
  exposed as ordinary attributes, so ``height``, ``min_height``, ``building:levels`` and
  ``building:min_level`` can be named as fields. Only features tagged ``building`` or
  ``building:part`` are footprints; unclosed building ways (the ``lines`` layer) are read too, so
  that they are accounted for (and rejected) rather than lost.

A path that is not a regular file (a FIFO, device or socket, which would block the read) is
refused, and so are such shapefile side files.

CRS: read from the source; ``[footprints] crs`` assigns one to a source that has none (a source
without a CRS and without an assignment is an error; a source whose CRS contradicts the
assignment is an error too). Target CRS: ``[project] crs`` if given, else the source CRS when it
is projected in metres, else the UTM zone (WGS 84, EPSG:326xx north / 327xx south) of the data's
centre. Coordinates are transformed with OSR in traditional GIS order (x = easting/longitude).
Geographic coordinates are never used as geometry. A Mercator source (e.g. Web Mercator EPSG:3857,
whose lengths are 1/cos(latitude) too long) or one in feet also goes to the UTM zone.

The local frame: :class:`cityseam.core.model.Frame` with ``origin`` = the lower-left corner of the data's
bounding box (target CRS) -- or of ``[footprints] clip`` when one is given -- rounded down to a
multiple of 100 m; the later stages subtract it so that coordinates keep their precision (the
footprints module applies it).
"""
from __future__ import annotations

import logging
import math
import os
import re
from dataclasses import dataclass, field
from typing import Optional

import numpy as np

from cityseam.core.model import CitySeamError, Frame, RawFeature, no_progress
from cityseam.core.tolerances import Tolerances

log = logging.getLogger(__name__)

OSMCONF = os.path.join(os.path.dirname(os.path.abspath(__file__)), "osmconf.ini")
ORIGIN_STEP = 100.0  # m: the local origin is the data's lower-left corner rounded down to this
OSM_FILTER = ("(building IS NOT NULL AND building <> 'no') OR "
              "(\"building:part\" IS NOT NULL AND \"building:part\" <> 'no')")

# The reader's remarks on a feature, turned into repair reasons by the footprints module.
NOTE_ORIENTATION = "ring orientation fixed"
NOTE_CURVES = "curves linearized"
NOTE_COLLECTION = "non-polygon members dropped"
NOTE_DELETED = "deleted in the .dbf"  # a shapefile record flagged deleted: the feature is rejected

FIELD_KEYS = ("height_field", "floors_field", "base_field", "base_floors_field", "building_id_field", "id_field")

_SHP_POLYGON = (5, 15, 25)
_SHP_LINE = (3, 13, 23)
_SHP_POINT = {1: "Point", 11: "Point", 21: "Point", 8: "MultiPoint", 18: "MultiPoint", 28: "MultiPoint",
              31: "MultiPatch"}


@dataclass
class ReadResult:
    """What :func:`read_features` read.

    frame:      target CRS and local origin (m).
    raw:        the features, rings in the target CRS (not shifted), in source order.
    source_crs: "EPSG:nnnn" when identified, else the CRS name.
    source:     the file path.
    source_crs_wkt: the source CRS as WKT (for rejected.geojson).
    driver:     "ESRI Shapefile" (pyshp) or the OGR driver's short name.
    layers:     the layer(s) read.
    notes:      per feature id, the reader's remarks (re-oriented rings, linearized curves, ...).
    fields:     the attribute names available (for OSM: the columns and every other_tags key seen).
    absent_fields: configured OSM tags that no feature carries (not an error: tags are optional).
    reprojected: whether coordinates were transformed.
    warnings:   GDAL warnings raised while reading.
    """

    frame: Frame
    raw: list[RawFeature]
    source_crs: str
    source: str
    source_crs_wkt: str = ""
    driver: str = ""
    layers: list[str] = field(default_factory=list)
    notes: dict[str, list[str]] = field(default_factory=dict)
    fields: list[str] = field(default_factory=list)
    absent_fields: list[str] = field(default_factory=list)
    reprojected: bool = False
    warnings: list[str] = field(default_factory=list)


# --------------------------------------------------------------------------------------------
# small helpers

_HSTORE = re.compile(r'"((?:[^"\\]|\\.)*)"\s*=>\s*(?:"((?:[^"\\]|\\.)*)"|(NULL))')
_UNESCAPE = re.compile(r"\\(.)")


def parse_hstore(text: Optional[str]) -> dict[str, Optional[str]]:
    """Parse an hstore string (``"k"=>"v","k2"=>NULL``, as in OGR's OSM ``other_tags``) into a dict.

    Backslash escapes inside keys and values are honoured; commas, ``=>`` and quotes inside
    quoted strings are kept. Garbage between pairs is skipped.
    """
    if not text:
        return {}
    out: dict[str, Optional[str]] = {}
    for m in _HSTORE.finditer(text):
        key = _UNESCAPE.sub(r"\1", m.group(1))
        out[key] = None if m.group(3) else _UNESCAPE.sub(r"\1", m.group(2))
    return out


def signed_area(ring: np.ndarray) -> float:
    """Signed shoelace area (m^2, or the CRS's units) of a ring (n,2), closed or open; > 0 when CCW."""
    if len(ring) < 3:
        return 0.0
    x, y = ring[:, 0] - ring[0, 0], ring[:, 1] - ring[0, 1]  # relative to vertex 0: its closing terms vanish
    return 0.5 * float(np.dot(x[:-1], y[1:]) - np.dot(x[1:], y[:-1]))


def _srs_from_text(text: str, what: str):
    from osgeo import osr

    srs = osr.SpatialReference()
    try:
        err = srs.SetFromUserInput(text)
    except RuntimeError as exc:
        raise CitySeamError(f"{what}: not a CRS GDAL understands ({text[:80]!r}): {exc}") from None
    if err != 0:
        raise CitySeamError(f"{what}: not a CRS GDAL understands ({text[:80]!r})")
    srs.SetAxisMappingStrategy(osr.OAMS_TRADITIONAL_GIS_ORDER)
    return srs


def _epsg(srs) -> Optional[int]:
    """The EPSG code of a CRS: its authority code, else the best identified match (>= 90 %)."""
    code = srs.GetAuthorityCode(None) if srs.GetAuthorityName(None) == "EPSG" else None
    if code is None:
        try:
            matches = srs.FindMatches()
        except RuntimeError:
            matches = []
        if matches and matches[0][1] >= 90 and matches[0][0].GetAuthorityName(None) == "EPSG":
            code = matches[0][0].GetAuthorityCode(None)
    return int(code) if code else None


def crs_label(srs) -> str:
    """``EPSG:nnnn`` when the CRS is identified, else its name."""
    code = _epsg(srs)
    return f"EPSG:{code}" if code else (srs.GetName() or "unknown CRS")


def _is_metric_projected(srs) -> bool:
    return bool(srs.IsProjected()) and abs(srs.GetLinearUnits() - 1.0) < 1e-12


def _is_mercator(srs) -> bool:
    """Normal-aspect Mercator (incl. Web Mercator EPSG:3857): metres on paper, scale 1/cos(lat) in fact."""
    return (srs.GetAttrValue("PROJECTION") or "").lower().startswith(("mercator", "popular_visualisation"))


def _source_is_good_target(srs) -> bool:
    """A projected source CRS in metres that is not a Mercator (whose scale error is ~30 % at 40 deg)."""
    return _is_metric_projected(srs) and not _is_mercator(srs)


def utm_epsg(lon: float, lat: float) -> int:
    """EPSG code of the WGS 84 UTM zone containing (lon, lat) in degrees: 326zz north, 327zz south."""
    zone = int(math.floor((lon + 180.0) / 6.0)) % 60 + 1
    return (32600 if lat >= 0 else 32700) + zone


class _GdalMessages:
    """Collect GDAL warnings/errors into a list instead of stderr (a context manager)."""

    def __init__(self):
        self.messages: list[str] = []

    def __call__(self, err_class, err_no, msg):
        from osgeo import gdal

        if err_class >= gdal.CE_Warning:
            self.messages.append(str(msg))

    def __enter__(self):
        from osgeo import gdal

        gdal.PushErrorHandler(self)
        return self

    def __exit__(self, *exc):
        from osgeo import gdal

        gdal.PopErrorHandler()
        return False


class _ThreadLocalConfig:
    """Set a GDAL config option for this thread only, and restore the previous value after."""

    def __init__(self, key: str, value: str):
        self.key, self.value, self.old = key, value, None

    def __enter__(self):
        from osgeo import gdal

        self.old = gdal.GetThreadLocalConfigOption(self.key, None)
        gdal.SetThreadLocalConfigOption(self.key, self.value)
        return self

    def __exit__(self, *exc):
        from osgeo import gdal

        gdal.SetThreadLocalConfigOption(self.key, self.old)
        return False


# --------------------------------------------------------------------------------------------
# a feature as read from a source, still in the source CRS

@dataclass
class _Src:
    fid: str
    rings: list[list[np.ndarray]]  # source CRS
    attributes: dict
    geom_type: str
    notes: list[str] = field(default_factory=list)


def _arr(points) -> np.ndarray:
    if not points:
        return np.zeros((0, 2))
    a = np.asarray(points, dtype=float)
    return np.ascontiguousarray(a[:, :2]) if a.ndim == 2 else np.zeros((0, 2))


def _contains_ring(outer: np.ndarray, inner: np.ndarray) -> bool:
    """True when most vertices of ``inner`` lie inside ``outer`` (both (n,2))."""
    import shapely

    poly = shapely.Polygon(outer) if len(outer) >= 3 else None
    if poly is None or not poly.is_valid:
        poly = shapely.make_valid(shapely.Polygon(outer)) if len(outer) >= 3 else None
        if poly is None:
            return False
    inside = shapely.contains_xy(poly, inner[:, 0], inner[:, 1])
    return bool(inside.mean() > 0.5)


def group_rings(rings: list[np.ndarray], outer_cw: bool = True) -> tuple[list[list[np.ndarray]], bool]:
    """Group the rings of one shapefile record into polygons by nesting, checking the orientation.

    rings: (n,2) arrays. outer_cw: the format's convention (shapefile: outer rings clockwise, holes
    counter-clockwise). A ring inside an even number of other rings is an outer ring, inside an odd
    number a hole of the smallest ring containing it (GDAL's reading too). Returns (polygons as
    [shell, hole, ...] lists, fixed): ``fixed`` says some ring's orientation disagreed with its role.
    """
    if not rings:
        return [], False
    sign = -1.0 if outer_cw else 1.0
    outer_by_orientation = [signed_area(r) * sign >= 0 for r in rings]
    if len(rings) == 1:
        return [[rings[0]]], not outer_by_orientation[0]
    n = len(rings)
    size = [abs(signed_area(r)) for r in rings]
    lo = [r.min(axis=0) if len(r) else np.zeros(2) for r in rings]
    hi = [r.max(axis=0) if len(r) else np.zeros(2) for r in rings]
    order = sorted(range(n), key=lambda i: -size[i])
    parent: list[Optional[int]] = [None] * n
    depth = [0] * n
    for pos, j in enumerate(order):
        for i in order[:pos]:  # larger rings first: the last container found is the smallest
            if size[i] > size[j] and np.all(lo[i] <= lo[j]) and np.all(hi[j] <= hi[i]) \
                    and _contains_ring(rings[i], rings[j]):
                parent[j] = i
        depth[j] = 0 if parent[j] is None else depth[parent[j]] + 1
    groups: dict[int, list[np.ndarray]] = {}
    for j in order:
        if depth[j] % 2 == 0:
            groups[j] = [rings[j]]
    for j in order:
        if depth[j] % 2 == 1:
            groups[parent[j]].append(rings[j])
    fixed = any(outer_by_orientation[i] != (depth[i] % 2 == 0) for i in range(n))
    return [groups[i] for i in sorted(groups)], fixed


def _field_error(path: str, key: str, name: str, available: list[str]) -> CitySeamError:
    close = [f for f in available if f.lower() == name.lower()]
    hint = f" (did you mean {close[0]!r}?)" if close else ""
    return CitySeamError(f"{path}: [footprints] {key} = {name!r}: no such field{hint}; "
                         f"available fields: {', '.join(available) or '(none)'}")


def _check_fields(path: str, cfg_fp: dict, available: list[str]) -> None:
    for key in FIELD_KEYS:
        name = cfg_fp.get(key) or ""
        if name and name not in available:
            raise _field_error(path, key, name, available)


def _feature_id(cfg_fp: dict, attrs: dict, default: str) -> str:
    key = cfg_fp.get("id_field") or ""
    if key:
        v = attrs.get(key)
        if v is not None and str(v).strip() != "":
            return str(v).strip()
    return default


def _unique_ids(feats: list[_Src]) -> None:
    """Make feature ids unique (a repeated id_field value gets ``~2``, ``~3``, ...)."""
    seen: dict[str, int] = {}
    for f in feats:
        n = seen.get(f.fid, 0) + 1
        seen[f.fid] = n
        if n > 1:
            f.fid = f"{f.fid}~{n}"


# --------------------------------------------------------------------------------------------
# shapefiles (pyshp)

_SHP_FILE_CODE = 9994  # the .shp/.shx header's first int (big-endian)
_DBF_DELETED, _DBF_LIVE = 0x2A, 0x20  # a .dbf record's first byte: '*' deleted (dBase, QGIS), ' ' live


def _sidecar(base: str, ext: str) -> Optional[str]:
    """The path of a shapefile's ``base + ext`` file in either case (``.dbf`` / ``.DBF``), or None."""
    for e in (ext, ext.upper()):
        if os.path.exists(base + e):
            return base + e
    return None


def _check_regular(path: str) -> None:
    """Refuse a FIFO, device or socket: opening or reading one blocks or never ends."""
    import stat

    try:
        mode = os.stat(path).st_mode
    except OSError as exc:
        raise CitySeamError(f"{path}: cannot read it: {exc.strerror or exc}") from None
    if stat.S_ISDIR(mode) or stat.S_ISREG(mode):
        return
    kind = "a FIFO (named pipe)" if stat.S_ISFIFO(mode) else "a socket" if stat.S_ISSOCK(mode) else "a device"
    raise CitySeamError(f"{path}: is {kind}, not a regular file; give the path of a footprint file")


def _check_shp_header(path: str) -> None:
    """A .shp starts with file code 9994 (big-endian) and version 1000 (little-endian) in 100 bytes."""
    import struct

    with open(path, "rb") as fh:
        head = fh.read(100)
    if len(head) < 100:
        raise CitySeamError(f"{path}: not a shapefile: {len(head)} bytes, shorter than the 100-byte .shp header")
    code, = struct.unpack(">i", head[:4])
    version, = struct.unpack("<i", head[28:32])
    if code != _SHP_FILE_CODE or version != 1000:
        raise CitySeamError(f"{path}: not a shapefile: the header has file code {code} and version {version} "
                            f"(a .shp has {_SHP_FILE_CODE} and 1000)")


@dataclass
class _Dbf:
    """The layout of a .dbf read directly (pyshp treats any flag but ' ' as deleted and cannot tell why).

    n: the record count of the header. flags: (n,) uint8, each record's first byte. block: the
    field names and all records as one byte string (the fast encoding check); fields: (name, type,
    offset in the record, size) per field; starts: (n,) each record's offset in ``data``.
    trailing: bytes after the last record beyond the end-of-file marker 0x1A.
    """

    n: int
    flags: np.ndarray
    block: bytes
    data: bytes
    fields: list
    starts: np.ndarray
    trailing: int

    def text(self):
        """The field names and each record's character (``C``) fields, as byte strings in file order."""
        yield from (f[0] for f in self.fields)
        for _name, ftype, offset, size in self.fields:
            if ftype == b"C":
                yield from (self.data[s + offset:s + offset + size] for s in self.starts.tolist())


def _read_dbf(path: str) -> _Dbf:
    """Parse the header of a .dbf and check that it is consistent with the file; raise CitySeamError if not."""
    import struct

    with open(path, "rb") as fh:
        data = fh.read()
    if len(data) < 33:
        raise CitySeamError(f"{path}: not a dBase file: {len(data)} bytes, shorter than its 32-byte header")
    n, header_len, record_len = struct.unpack("<4xLHH", data[:12])
    fields, pos, width = [], 32, 1
    while pos + 32 <= min(header_len, len(data)) and data[pos] != 0x0D:
        name = data[pos:pos + 11].split(b"\x00")[0]
        ftype, size = data[pos + 11:pos + 12], data[pos + 16]
        fields.append((name, ftype, width, size))
        width += size
        pos += 32
    bad = ""
    if pos >= len(data) or data[pos] != 0x0D:
        bad = "the field list lacks its terminator 0x0D"
    elif header_len < pos + 1 or record_len != width:
        bad = f"the header says {header_len}-byte header and {record_len}-byte records, its fields {width} bytes"
    elif header_len + n * record_len > len(data):
        have = max(len(data) - header_len, 0) // max(record_len, 1)
        bad = f"the header says {n} records but the file holds only {have} (truncated?)"
    if bad:
        raise CitySeamError(f"{path}: not a readable dBase file: {bad}")
    starts = header_len + record_len * np.arange(n, dtype=np.int64)
    flags = np.frombuffer(data, dtype=np.uint8)[starts] if n else np.zeros(0, np.uint8)
    wrong = np.flatnonzero((flags != _DBF_LIVE) & (flags != _DBF_DELETED))
    if len(wrong):
        k = int(wrong[0])
        raise CitySeamError(f"{path}: corrupt: record {k} starts with byte 0x{int(flags[k]):02X}, neither ' ' (live) "
                            f"nor '*' (deleted); {len(wrong)} of {n} records are like that")
    end = header_len + n * record_len
    rest = data[end:]
    trailing = len(rest) - (1 if rest[:1] == b"\x1a" else 0)
    block = b"".join(f[0] for f in fields) + data[header_len:end]
    return _Dbf(n=n, flags=flags, block=block, data=data, fields=fields, starts=starts, trailing=trailing)


def _decodes(dbf: _Dbf, encoding: str) -> bool:
    """Whether the names and text fields of a .dbf decode strictly; a multi-byte character cut at a
    field's end (a writer that truncated UTF-8 to the field width) counts as decoding."""
    try:
        dbf.block.decode(encoding)  # most files: all of it at once
        return True
    except UnicodeDecodeError:
        pass
    for c in dbf.text():
        c = c.rstrip(b" \x00")
        try:
            c.decode(encoding)
        except UnicodeDecodeError as exc:
            if not (encoding == "utf-8" and exc.reason == "unexpected end of data"):
                return False
    return True


def _dbf_encoding(path: str, base: str, dbf: _Dbf) -> tuple[str, list[str]]:
    """The text encoding of a .dbf and the warnings about it.

    The ``.cpg`` names it when present; without one, text that is valid UTF-8 is read as UTF-8,
    anything else as Windows-1252 (Latin-1 with the Windows additions; plain Latin-1 for the five
    bytes Windows-1252 leaves undefined), with a warning: without the fallback, undecodable bytes
    would become U+FFFD and different names could merge into one id.
    """
    import codecs

    cpg = _sidecar(base, ".cpg")
    if cpg:
        with open(cpg, encoding="ascii", errors="replace") as fh:
            enc = fh.read().strip()
        if enc:
            try:
                encoding = codecs.lookup(enc.replace("ANSI ", "cp")).name
            except LookupError:
                log.warning("%s: unknown code page %r in .cpg; reading attributes as UTF-8", path, enc)
            else:
                if _decodes(dbf, encoding):
                    return encoding, []
                return encoding, [f"{base}.dbf: text is not valid {encoding} (as {cpg} says); undecodable bytes "
                                  f"read as U+FFFD"]
    if _decodes(dbf, "utf-8"):
        return "utf-8", []
    fallback = "cp1252" if _decodes(dbf, "cp1252") else "latin-1"
    return fallback, [f"{base}.dbf: text is not valid UTF-8 and there is no .cpg; read as {fallback} "
                      f"(add a .cpg naming the code page to choose another)"]


def _check_layer(path: str, cfg_fp: dict, name: str) -> None:
    """A shapefile has one layer, named after the file: a different ``[footprints] layer`` is an error."""
    wanted = cfg_fp.get("layer") or ""
    if wanted and wanted != name:
        raise CitySeamError(f"{path}: [footprints] layer = {wanted!r}: a shapefile has one layer, {name!r}; "
                            f"remove layer (or set it to {name!r})")


def _shape_source(fid: str, shp, attrs: dict) -> _Src:
    """One pyshp shape with its attributes as a feature in the source CRS."""
    st = shp.shapeType
    if st == 0 or not shp.points:
        return _Src(fid, [], attrs, "None" if st == 0 else "Empty")
    pts = _arr(shp.points)
    bounds = list(shp.parts) + [len(pts)]
    rings = [pts[bounds[k]:bounds[k + 1]] for k in range(len(bounds) - 1)]
    if st in _SHP_POLYGON:
        polys, fixed = group_rings(rings, outer_cw=True)
        gt = "Polygon" if len(polys) == 1 else "MultiPolygon"
        return _Src(fid, polys, attrs, gt, [NOTE_ORIENTATION] if fixed else [])
    if st in _SHP_LINE:
        return _Src(fid, [[r] for r in rings], attrs, "LineString" if len(rings) == 1 else "MultiLineString")
    return _Src(fid, [], attrs, _SHP_POINT.get(st, f"shape type {st}"))


def _read_shapefile(path: str, cfg_fp: dict, progress):
    """Read a shapefile: (features, CRS or None, driver, layers, fields, absent fields, warnings).

    Shape i belongs to record i of the .dbf, deleted or not; a record flagged deleted (``*``)
    gives a feature noted :data:`NOTE_DELETED` (no attributes, its shape kept for rejected.geojson).
    A .shp that is not one, a missing or inconsistent .dbf, or shape and record counts that differ
    are errors naming the file.
    """
    import shapefile

    base = os.path.splitext(path)[0]
    name = os.path.basename(base)
    _check_layer(path, cfg_fp, name)
    _check_shp_header(path)
    dbf_path = _sidecar(base, ".dbf")
    if dbf_path is None:
        raise CitySeamError(f"{path}: the attribute file {name}.dbf is missing (a shapefile needs its .shp, .shx "
                            f"and .dbf side by side)")
    for ext in (".shx", ".prj", ".cpg"):
        if _sidecar(base, ext):
            _check_regular(_sidecar(base, ext))
    _check_regular(dbf_path)
    dbf = _read_dbf(dbf_path)
    encoding, warnings = _dbf_encoding(path, base, dbf)
    for w in warnings:
        log.warning("%s", w)
    if dbf.trailing > 0:
        warnings.append(f"{dbf_path}: {dbf.trailing} bytes after the last of its {dbf.n} records ignored")
    try:
        reader = shapefile.Reader(path, encoding=encoding, encodingErrors="replace")
    except Exception as exc:  # pyshp raises ShapefileException, OSError, struct.error ...
        raise CitySeamError(f"{path}: cannot read the shapefile: {exc}") from None
    with reader:
        fields = [f[0] for f in reader.fields[1:]]
        if dbf.n:
            _check_fields(path, cfg_fp, fields)
        prj = _sidecar(base, ".prj")
        text = ""
        if prj:
            with open(prj, encoding="utf-8", errors="replace") as fh:
                text = fh.read().strip()
        srs = _srs_from_text(text, f"{base}.prj") if text else None
        feats = _shape_records(path, reader, dbf, cfg_fp, progress)
    return feats, srs, "ESRI Shapefile", [name], fields, [], warnings


def _shape_records(path: str, reader, dbf: _Dbf, cfg_fp: dict, progress) -> list[_Src]:
    """Pair shape i with record i; pyshp's record iterator skips deleted records, so it advances on live ones."""
    n = dbf.n
    feats: list[_Src] = []
    records = reader.iterRecords()
    try:
        for i, shp in enumerate(reader.iterShapes()):
            if i >= n:
                raise CitySeamError(f"{path}: more shapes than the {n} records of its .dbf; shapes and records "
                                    f"are paired by position, so the file is inconsistent")
            if dbf.flags[i] == _DBF_DELETED:
                feats.append(_shape_source(str(i), shp, {}))
                feats[-1].notes.insert(0, NOTE_DELETED)
                continue
            attrs = next(records).as_dict()
            feats.append(_shape_source(_feature_id(cfg_fp, attrs, str(i)), shp, attrs))
            if i % 2000 == 0:
                progress("reading footprints", i / max(n, 1))
    except CitySeamError:
        raise
    except Exception as exc:
        raise CitySeamError(f"{path}: cannot read record {len(feats)}: {exc}") from None
    if len(feats) != n:
        raise CitySeamError(f"{path}: {len(feats)} shapes but {n} records in its .dbf; shapes and records are "
                            f"paired by position, so the file is inconsistent")
    return feats


# --------------------------------------------------------------------------------------------
# OGR sources

def _ogr_geometry(g) -> tuple[str, list[list[np.ndarray]], list[str]]:
    """(geom_type, polygons as ring lists (or lines as one-ring lists), notes) of an OGR geometry."""
    from osgeo import ogr

    if g is None:
        return "None", [], []
    if g.IsEmpty():
        return "Empty", [], []
    notes: list[str] = []
    if ogr.GT_IsNonLinear(g.GetGeometryType()):
        g = g.GetLinearGeometry()
        notes.append(NOTE_CURVES)
    t = ogr.GT_Flatten(g.GetGeometryType())
    if t == ogr.wkbPolygon:
        return "Polygon", [_ogr_rings(g)], notes
    if t == ogr.wkbMultiPolygon:
        return "MultiPolygon", [_ogr_rings(g.GetGeometryRef(i)) for i in range(g.GetGeometryCount())], notes
    if t in (ogr.wkbLineString, ogr.wkbLinearRing):
        return "LineString", [[_arr(g.GetPoints())]], notes
    if t == ogr.wkbMultiLineString:
        return "MultiLineString", [[_arr(g.GetGeometryRef(i).GetPoints())] for i in range(g.GetGeometryCount())], notes
    if t == ogr.wkbGeometryCollection:
        polys, other = [], 0
        for i in range(g.GetGeometryCount()):
            sub_t, sub_polys, sub_notes = _ogr_geometry(g.GetGeometryRef(i))
            if sub_t in ("Polygon", "MultiPolygon"):
                polys.extend(sub_polys)
            elif sub_t != "Empty":
                other += 1
        if not polys:
            return "GeometryCollection", [], notes
        if other:
            notes.append(f"{NOTE_COLLECTION}: {other}")
        return "MultiPolygon", polys, notes
    return ogr.GeometryTypeToName(t).replace(" ", ""), [], notes


def _ogr_rings(poly) -> list[np.ndarray]:
    return [_arr(poly.GetGeometryRef(i).GetPoints()) for i in range(poly.GetGeometryCount())]


def _orientation_notes(polys: list[list[np.ndarray]]) -> bool:
    """True when a GeoJSON polygon breaks RFC 7946 (outer rings CCW, holes CW)."""
    for rings in polys:
        for k, r in enumerate(rings):
            a = signed_area(r)
            if (k == 0 and a < 0) or (k > 0 and a > 0):
                return True
    return False


def _is_osm(path: str) -> bool:
    p = path.lower()
    return p.endswith(".osm") or p.endswith(".pbf") or p.endswith(".osm.bz2")


def _choose_layer(ds, path: str, wanted: str):
    from osgeo import ogr

    names = [ds.GetLayer(i).GetName() for i in range(ds.GetLayerCount())]
    if wanted:
        lyr = ds.GetLayerByName(wanted)
        if lyr is None:
            raise CitySeamError(f"{path}: [footprints] layer = {wanted!r}: no such layer; layers: {', '.join(names)}")
        return lyr
    if len(names) == 1:
        return ds.GetLayer(0)
    polygonal = [n for n in names if ogr.GT_Flatten(ds.GetLayerByName(n).GetGeomType())
                 in (ogr.wkbPolygon, ogr.wkbMultiPolygon, ogr.wkbCurvePolygon, ogr.wkbMultiSurface)]
    if len(polygonal) == 1:
        return ds.GetLayerByName(polygonal[0])
    if not names:
        raise CitySeamError(f"{path}: no layers")
    raise CitySeamError(f"{path}: {len(names)} layers; choose one with [footprints] layer = "
                        f"one of {', '.join(names)}")


def _attribute_reader(defn):
    """A fast ``feature -> {name: value}`` for one layer definition (OGR's Feature.items() is slow)."""
    from osgeo import ogr

    getters = []
    for i in range(defn.GetFieldCount()):
        fd = defn.GetFieldDefn(i)
        t = fd.GetType()
        if t == ogr.OFTInteger:
            get = ogr.Feature.GetFieldAsInteger
        elif t == ogr.OFTInteger64:
            get = ogr.Feature.GetFieldAsInteger64
        elif t == ogr.OFTReal:
            get = ogr.Feature.GetFieldAsDouble
        elif t == ogr.OFTString:
            get = ogr.Feature.GetFieldAsString
        else:
            get = ogr.Feature.GetField
        getters.append((i, fd.GetName(), get))

    def read(f) -> dict:
        return {name: (get(f, i) if f.IsFieldSetAndNotNull(i) else None) for i, name, get in getters}

    return read


def _read_layer(lyr, cfg_fp: dict, osm: bool, geojson: bool, progress, total: int, done: int) -> list[_Src]:
    """Read every feature of an OGR layer (its attribute filter already set)."""
    feats: list[_Src] = []
    lyr.ResetReading()
    read_attrs = _attribute_reader(lyr.GetLayerDefn())
    for k, f in enumerate(lyr):
        attrs = read_attrs(f)
        if osm:
            tags = parse_hstore(attrs.pop("other_tags", None))
            for key, v in tags.items():
                attrs.setdefault(key, v)
            if attrs.get("osm_way_id"):
                default = f"way/{attrs['osm_way_id']}"
            elif attrs.get("osm_id") and lyr.GetName() == "multipolygons":
                default = f"relation/{attrs['osm_id']}"
            elif attrs.get("osm_id"):
                default = f"way/{attrs['osm_id']}"
            else:
                default = str(f.GetFID())
        else:
            default = str(f.GetFID())
        gtype, polys, notes = _ogr_geometry(f.GetGeometryRef())
        if geojson and gtype in ("Polygon", "MultiPolygon") and _orientation_notes(polys):
            notes.append(NOTE_ORIENTATION)
        feats.append(_Src(_feature_id(cfg_fp, attrs, default), polys, attrs, gtype, notes))
        if k % 2000 == 0 and total > 0:
            progress("reading footprints", min(1.0, (done + k) / total))
    return feats


def _read_ogr(path: str, cfg_fp: dict, progress):
    from osgeo import gdal

    if _is_osm(path) and not os.path.exists(OSMCONF):
        raise CitySeamError(f"{path}: cannot read OSM data: CitySeam's {OSMCONF} is missing from the installation")
    with _ThreadLocalConfig("OSM_CONFIG_FILE", OSMCONF), _GdalMessages() as msgs:
        try:
            ds = gdal.OpenEx(path, gdal.OF_VECTOR | gdal.OF_READONLY)
        except RuntimeError as exc:
            ds, err = None, str(exc)
        else:
            err = gdal.GetLastErrorMsg()
        if ds is None:
            raise CitySeamError(f"{path}: GDAL cannot open it as a vector source ({err or 'unknown format'})")
        driver = ds.GetDriver().ShortName
        osm = driver == "OSM"
        # RFC 7946 (WGS 84 lon/lat) defines ring orientation; GeoJSON 2008 (with a projected crs) does not
        srs0 = None if osm else _choose_layer(ds, path, cfg_fp.get("layer") or "").GetSpatialRef()
        geojson = driver in ("GeoJSON", "GeoJSONSeq") and (srs0 is None or bool(srs0.IsGeographic()))
        layers: list = []
        if osm:
            wanted = cfg_fp.get("layer") or ""
            if wanted:
                layers = [_choose_layer(ds, path, wanted)]
            else:
                layers = [ds.GetLayerByName("lines"), ds.GetLayerByName("multipolygons")]
            for lyr in layers:
                if lyr.GetLayerDefn().GetFieldIndex("building") >= 0:
                    lyr.SetAttributeFilter(OSM_FILTER)
        else:
            layers = [_choose_layer(ds, path, cfg_fp.get("layer") or "")]
        srs = layers[-1].GetSpatialRef()
        if srs is not None:
            srs = srs.Clone()
            from osgeo import osr

            srs.SetAxisMappingStrategy(osr.OAMS_TRADITIONAL_GIS_ORDER)
        columns: list[str] = []
        for lyr in layers:
            defn = lyr.GetLayerDefn()
            for i in range(defn.GetFieldCount()):
                name = defn.GetFieldDefn(i).GetName()
                if name not in columns and not (osm and name == "other_tags"):
                    columns.append(name)
        total = 0 if osm else max(layers[0].GetFeatureCount(), 0)
        if not osm and (total or layers[0].GetFeatureCount() < 0):  # an empty layer: "no features", below
            _check_fields(path, cfg_fp, columns)
        feats: list[_Src] = []
        for lyr in layers:
            feats.extend(_read_layer(lyr, cfg_fp, osm, geojson, progress, total, len(feats)))
        names = [lyr.GetName() for lyr in layers]
        ds = None
    fields = list(columns)
    absent: list[str] = []
    if osm:
        seen = set()
        for f in feats:
            seen.update(f.attributes)
        fields = columns + sorted(seen - set(columns))
        for key in FIELD_KEYS:
            name = cfg_fp.get(key) or ""
            if name and name not in seen and name not in columns:
                absent.append(name)
        heights = [cfg_fp.get(k) for k in ("height_field", "floors_field") if cfg_fp.get(k)]
        if heights and all(h in absent for h in heights) and not cfg_fp.get("default_height"):
            raise _field_error(path, "height_field" if cfg_fp.get("height_field") else "floors_field",
                               heights[0], fields)
    return feats, srs, driver, names, fields, absent, msgs.messages


# --------------------------------------------------------------------------------------------
# the public entry point

def read_features(cfg_fp: dict, project: dict, tol: Tolerances, progress=no_progress) -> ReadResult:
    """Read the configured footprint source into raw features in the target CRS.

    cfg_fp: the validated ``[footprints]`` dict (``path`` absolute); project: the ``[project]``
    dict (``crs``). Returns a :class:`ReadResult`; rings are (n,2) float64 arrays in the target
    CRS (metres), as read (possibly unclosed or invalid: validation is the footprints module's).
    Raises CitySeamError naming the file for a missing/unreadable file, an unknown field or
    layer, or a missing/contradictory CRS.
    """
    from osgeo import osr

    path = cfg_fp["path"]
    if not path or not os.path.exists(path):
        raise CitySeamError(f"{path}: footprint file not found")
    if os.path.isdir(path) and not path.lower().endswith(".gdb"):
        raise CitySeamError(f"{path}: is a folder, not a footprint file")
    _check_regular(path)
    progress("reading footprints", 0.0)
    if path.lower().endswith(".shp"):
        feats, srs, driver, layers, fields, absent, warnings = _read_shapefile(path, cfg_fp, progress)
    else:
        feats, srs, driver, layers, fields, absent, warnings = _read_ogr(path, cfg_fp, progress)
    if not feats:
        what = "no building or building:part features" if driver == "OSM" else "no features"
        raise CitySeamError(f"{path}: {what} in layer(s) {', '.join(layers)}")
    _unique_ids(feats)

    # --- source CRS
    assigned = cfg_fp.get("crs") or ""
    if assigned:
        given = _srs_from_text(assigned, f"{path}: [footprints] crs = {assigned!r}")
        if srs is None:
            srs = given
        elif not srs.IsSame(given, ["IGNORE_DATA_AXIS_TO_SRS_AXIS_MAPPING=YES",
                                    "CRITERION=EQUIVALENT_EXCEPT_AXIS_ORDER_GEOGCRS"]):
            raise CitySeamError(f"{path}: the file declares its CRS as {crs_label(srs)} but [footprints] crs = "
                                f"{assigned!r}; remove [footprints] crs (it only assigns a CRS to files without "
                                f"one) or fix the file's CRS")
    if srs is None:
        raise CitySeamError(f"{path}: the file has no CRS (no .prj / no layer SRS); set [footprints] crs, "
                            f"e.g. crs = \"EPSG:26914\" (CitySeam never assumes one)")

    # --- all coordinates in one array (for one transform)
    chunks = [r for f in feats for rings in f.rings for r in rings]
    coords = np.concatenate(chunks) if chunks else np.zeros((0, 2))
    finite = np.isfinite(coords).all(axis=1) if len(coords) else np.zeros(0, bool)

    # --- target CRS
    wanted = project.get("crs") or ""
    if wanted:
        target = _srs_from_text(wanted, f"[project] crs = {wanted!r}")
        if not _is_metric_projected(target):
            raise CitySeamError(f"[project] crs = {wanted!r}: must be a projected CRS in metres "
                                f"(e.g. a UTM zone); {crs_label(target)} is not")
    elif _source_is_good_target(srs):
        target = srs
    else:
        if not finite.any():
            target = srs if srs.IsProjected() else _srs_from_text("EPSG:32631", "UTM")
        else:
            wgs = _srs_from_text("EPSG:4326", "WGS 84")
            lo, hi = coords[finite].min(axis=0), coords[finite].max(axis=0)
            if srs.IsSame(wgs, ["IGNORE_DATA_AXIS_TO_SRS_AXIS_MAPPING=YES"]):
                centre = (lo + hi) / 2.0
            else:
                to_wgs = osr.CoordinateTransformation(srs, wgs)
                centre = np.asarray(to_wgs.TransformPoint(*((lo + hi) / 2.0))[:2])
            if not (-180.0 <= centre[0] <= 180.0 and -90.0 <= centre[1] <= 90.0):
                raise CitySeamError(f"{path}: coordinates around {((lo + hi) / 2).tolist()} are not valid "
                                    f"in {crs_label(srs)} (wrong [footprints] crs?)")
            target = _srs_from_text(f"EPSG:{utm_epsg(centre[0], centre[1])}", "UTM")

    same = target is srs or srs.IsSame(target, ["IGNORE_DATA_AXIS_TO_SRS_AXIS_MAPPING=YES"])
    if not same and len(coords):
        ct = osr.CoordinateTransformation(srs, target)
        if ct is None:
            raise CitySeamError(f"{path}: no transformation from {crs_label(srs)} to {crs_label(target)}")
        out = np.full_like(coords, np.nan)
        ok = np.flatnonzero(finite)
        if len(ok):
            res = np.asarray(ct.TransformPoints(coords[ok]), dtype=float)
            out[ok] = res[:, :2]
        out[~np.isfinite(out).all(axis=1)] = np.nan  # failed points are marked as non-finite
        target_coords = out
    else:
        target_coords = coords
    progress("reading footprints", 1.0)

    # --- local frame
    good = np.isfinite(target_coords).all(axis=1) if len(target_coords) else np.zeros(0, bool)
    clip = cfg_fp.get("clip") or []
    if clip:
        origin = (float(math.floor(clip[0] / ORIGIN_STEP) * ORIGIN_STEP),
                  float(math.floor(clip[1] / ORIGIN_STEP) * ORIGIN_STEP))
    elif good.any():
        lo = target_coords[good].min(axis=0)
        origin = (float(math.floor(lo[0] / ORIGIN_STEP) * ORIGIN_STEP),
                  float(math.floor(lo[1] / ORIGIN_STEP) * ORIGIN_STEP))
    else:
        origin = (0.0, 0.0)
    frame = Frame(crs_wkt=target.ExportToWkt(), crs_name=crs_label(target), origin=origin, epsg=_epsg(target))

    # --- raw features: split the transformed array back
    raw: list[RawFeature] = []
    notes: dict[str, list[str]] = {}
    pos = 0
    for f in feats:
        rings_t = []
        for rings in f.rings:
            rr = []
            for r in rings:
                rr.append(target_coords[pos:pos + len(r)])
                pos += len(r)
            rings_t.append(rr)
        geometry = _geojson_source(f)
        raw.append(RawFeature(fid=f.fid, rings=rings_t, attributes=f.attributes, geom_type=f.geom_type,
                              geometry=geometry))
        if f.notes:
            notes[f.fid] = list(f.notes)
    return ReadResult(frame=frame, raw=raw, source_crs=crs_label(srs), source=path,
                      source_crs_wkt=srs.ExportToWkt(), driver=driver, layers=layers, notes=notes,
                      fields=fields, absent_fields=absent, reprojected=not same, warnings=warnings)


def source_fields(path: str, layer: str = "") -> list[str]:
    """The attribute names a footprint source offers (for OSM: the columns and every tag seen).

    For GUIs and `cityseam check` hints; raises CitySeamError like :func:`read_features`.
    """
    cfg = {"path": path, "layer": layer}
    if os.path.exists(path):
        _check_regular(path)
    if path.lower().endswith(".shp"):
        return _read_shapefile(path, cfg, no_progress)[4]
    return _read_ogr(path, cfg, no_progress)[4]


def _geojson_source(f: _Src) -> Optional[dict]:
    """A GeoJSON-like geometry in the source CRS; coordinates are (n,2) numpy arrays (not lists)."""
    if not f.rings:
        return None
    if f.geom_type in ("LineString", "MultiLineString"):
        if len(f.rings) == 1:
            return {"type": "LineString", "coordinates": f.rings[0][0]}
        return {"type": "MultiLineString", "coordinates": [p[0] for p in f.rings]}
    if len(f.rings) == 1:
        return {"type": "Polygon", "coordinates": list(f.rings[0])}
    return {"type": "MultiPolygon", "coordinates": [list(p) for p in f.rings]}
