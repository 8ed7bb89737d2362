"""The compiled core of CitySeam, through ctypes (one library, ``libcsmesh.so``):

- csmesh.cpp: the 2D mesher behind :func:`cityseam.mesh2d.tri2d.mesh_domains` (:func:`mesh_domains`) and
  the stitch's exact size field (:class:`SizeField`);
- cscheck.cpp: the surface's self-intersection check (:func:`self_intersections`), its edge table
  (:func:`edge_table`), the triangles' measures (:func:`measures`), their orientation
  (:func:`orient`), the terrain fit (:func:`terrain_dev`) and the ground's bilinear sampler
  (:func:`bilinear`), the same counts and bits as their numpy versions;
- csraster.cpp: the z-buffer rasteriser of the report's surface picture (:func:`raster`).

``make setup`` builds ``libcsmesh.so`` next to this file (``make native``: g++ and the vendored CDT
headers in ``cdt/``, MPL-2.0). Without it (a FreeCAD install with no compiler) ``available()`` is
False and every caller runs its numpy (or matplotlib) version instead, with the same rules and slower.

The mesher's algorithm is described at the top of csmesh.cpp. Each domain is meshed on its own
(the domains share nothing), on up to ``threads`` threads; ctypes releases the GIL during the calls.
"""
from __future__ import annotations

import ctypes
import os

import numpy as np

from cityseam.core.model import CitySeamError

LIBRARY = os.path.join(os.path.dirname(os.path.abspath(__file__)), "libcsmesh.so")
SOURCES = [os.path.join(os.path.dirname(LIBRARY), name) for name in ("csmesh.cpp", "cscheck.cpp", "csraster.cpp")]
_MSG_LEN = 256
_lib = None

COORD_LIMIT = 1e9
"""The largest |coordinate| (m, local frame) passed to the compiled code: 25 times the Earth's
circumference. NaN, +-inf or larger values (a DEM's undeclared nodata, a broken vertex) made the
mesher crash (SIGSEGV, std::length_error) or allocate without end; the wrappers refuse them first."""


def _load():
    global _lib
    if _lib is None:
        lib = ctypes.CDLL(LIBRARY)
        d, i64, ptr = ctypes.c_double, ctypes.c_int64, ctypes.c_void_p
        lib.csm_mesh.restype = ptr
        lib.csm_mesh.argtypes = [i64, ptr, ptr, ptr, ptr, ptr, ptr, d, ctypes.c_int, ctypes.c_int]
        lib.csm_count.restype = i64
        lib.csm_count.argtypes = [ptr, ctypes.c_int]
        lib.csm_fetch.restype = None
        lib.csm_fetch.argtypes = [ptr, ptr, ptr, ptr, ptr, ptr, ptr, i64]
        lib.csm_free.restype = None
        lib.csm_free.argtypes = [ptr]
        lib.csm_size_new.restype = ptr
        lib.csm_size_new.argtypes = [i64, ptr, ptr, ctypes.c_int]
        lib.csm_size_add.restype = None
        lib.csm_size_add.argtypes = [ptr, i64, ptr, ptr, ctypes.c_int]
        lib.csm_size_query.restype = None
        lib.csm_size_query.argtypes = [ptr, i64, ptr, d, d, ptr, ctypes.c_int]
        lib.csm_size_free.restype = None
        lib.csm_size_free.argtypes = [ptr]
        lib.csm_self_intersections.restype = i64
        lib.csm_self_intersections.argtypes = [i64, ptr, ptr, ptr, d, d, ctypes.c_int]
        lib.csm_global_faces.restype = i64
        lib.csm_global_faces.argtypes = [i64, ptr, ptr, ptr, ptr, ptr, ctypes.c_int]
        lib.csm_lift.restype = None
        lib.csm_lift.argtypes = [i64, ptr, ptr, ptr, ptr, ptr, ptr]
        lib.csm_first_ids.restype = i64
        lib.csm_first_ids.argtypes = [i64, ptr, ptr, i64, ptr, ptr, ptr]
        lib.csm_project.restype = None
        lib.csm_project.argtypes = [i64, ptr, ptr, ptr, ptr, ptr, ptr, ptr, ctypes.c_int]
        lib.csm_bilinear.restype = None
        lib.csm_bilinear.argtypes = [i64, i64, ptr, d, d, d, d, i64, ptr, ptr]
        lib.csm_edge_table.restype = i64
        lib.csm_edge_table.argtypes = [i64, ptr, i64, ptr, ptr, i64, ctypes.c_int]
        lib.csm_measures.restype = None
        lib.csm_measures.argtypes = [i64, ptr, ptr, ptr, ptr, ptr, ctypes.c_int]
        lib.csm_terrain_dev.restype = None
        lib.csm_terrain_dev.argtypes = [i64, ptr, ptr, i64, i64, ptr, d, d, d, d, ptr, ctypes.c_int]
        lib.csm_orient.restype = None
        lib.csm_orient.argtypes = [i64, ptr, ptr, ptr, ptr, ptr, ptr, ctypes.c_int]
        lib.csm_raster.restype = i64
        lib.csm_raster.argtypes = [i64, ptr, i64, ptr, ptr, ctypes.c_int, ctypes.c_int, ctypes.c_int, d, d,
                                   ctypes.c_int, ptr]
        _lib = lib
    return _lib


def available() -> bool:
    """The library is built and not older than its source."""
    if not os.path.exists(LIBRARY):
        return False
    if any(os.path.getmtime(s) > os.path.getmtime(LIBRARY) for s in SOURCES if os.path.exists(s)):
        return False
    try:
        _load()
    except (OSError, AttributeError):  # not loadable, or an old build without a function
        return False
    return True


def _coords(func: str, name: str, a: np.ndarray) -> np.ndarray:
    """a, unchanged, when every entry is finite and within +-COORD_LIMIT; else CitySeamError naming the
    function, the array and the first bad value (which never reaches C++)."""
    if a.size and not (a.min() >= -COORD_LIMIT and a.max() <= COORD_LIMIT):  # NaN fails both
        flat = a.reshape(-1)
        k = int(np.flatnonzero(~(np.abs(flat) <= COORD_LIMIT))[0])
        row = k // a.shape[-1] if a.ndim > 1 else k
        raise CitySeamError(f"native.{func}: {name}[{row}] holds "
                            f"{flat[k]!r}: not a finite coordinate within +-{COORD_LIMIT:g} m (refused before "
                            "the compiled code; it comes from a non-finite or absurd input value)")
    return a


def _not_nan(func: str, name: str, a: np.ndarray) -> np.ndarray:
    """a, unchanged, when no entry is NaN (sizes and weights may be +inf); else CitySeamError."""
    if a.size and np.isnan(a).any():
        raise CitySeamError(f"native.{func}: {name} holds NaN (refused before the compiled code)")
    return a


def _ptr(a: np.ndarray) -> int:
    return a.ctypes.data


def _threads(threads: int | None) -> int:
    """The thread count to pass: the caller's, or (None or 0) all cores up to 8."""
    return int(threads or max(1, min(os.cpu_count() or 1, 8)))


def _triangles(F: np.ndarray, n_vertices: int) -> np.ndarray:
    """F as contiguous (m,3) int64; raises ValueError when an index is not one of the n_vertices."""
    F = np.ascontiguousarray(F, dtype=np.int64).reshape(-1, 3)
    if len(F) and (F.min() < 0 or F.max() >= n_vertices):
        raise ValueError("a triangle has a bad vertex index")
    return F


def mesh_domains(uv, maxh, pt_off, seg, seg_off, dom_maxh, grading: float, smooth: int = 3,
                 threads: int | None = None) -> dict:
    """Arrays and result as :func:`cityseam.mesh2d.tri2d.mesh_domains`; raises OSError when not built."""
    lib = _load()
    uv = np.ascontiguousarray(uv, dtype=np.float64).reshape(-1, 2)
    maxh = np.ascontiguousarray(maxh, dtype=np.float64).reshape(-1)
    pt_off = np.ascontiguousarray(pt_off, dtype=np.int64)
    seg = np.ascontiguousarray(seg, dtype=np.int64).reshape(-1, 2)
    seg_off = np.ascontiguousarray(seg_off, dtype=np.int64)
    dom_maxh = np.ascontiguousarray(dom_maxh, dtype=np.float64)
    _coords("mesh_domains", "uv", uv)
    _not_nan("mesh_domains", "maxh", maxh)
    _not_nan("mesh_domains", "dom_maxh", dom_maxh)
    n_dom = len(pt_off) - 1
    if len(uv) != len(maxh) or pt_off[-1] != len(uv) or seg_off[-1] != len(seg) or len(dom_maxh) != n_dom:
        raise ValueError("inconsistent domain arrays")
    handle = lib.csm_mesh(n_dom, _ptr(uv), _ptr(maxh), _ptr(pt_off), _ptr(seg), _ptr(seg_off), _ptr(dom_maxh),
                          float(grading), int(smooth), _threads(threads))
    try:
        n_pts, n_tri, n_fail, n_ins = (lib.csm_count(handle, k) for k in range(4))
        out_uv = np.empty((n_pts, 2))
        out_pt_off = np.empty(n_dom + 1, dtype=np.int64)
        out_tri = np.empty((n_tri, 3), dtype=np.int64)
        out_tri_off = np.empty(n_dom + 1, dtype=np.int64)
        failed = np.empty(max(n_fail, 1), dtype=np.int64)
        msgs = ctypes.create_string_buffer(_MSG_LEN * max(n_fail, 1))
        lib.csm_fetch(handle, _ptr(out_uv), _ptr(out_pt_off), _ptr(out_tri), _ptr(out_tri_off), _ptr(failed),
                      ctypes.addressof(msgs), _MSG_LEN)
    finally:
        lib.csm_free(handle)
    raw = msgs.raw
    fails = [[int(failed[k]), raw[k * _MSG_LEN:(k + 1) * _MSG_LEN].split(b"\0", 1)[0].decode("utf-8", "replace")]
             for k in range(n_fail)]
    return {"out_uv": out_uv, "out_pt_off": out_pt_off, "out_tri": out_tri, "out_tri_off": out_tri_off,
            "info": {"failed": fails, "rounds": 0, "points": int(n_pts), "inserted": int(n_ins),
                     "engine": "native"}}


def self_intersections_fit(F, patch) -> bool:
    """Whether :func:`self_intersections` takes these triangles (fewer than 2^32) and patches (0 ..
    2^29 - 1: a grid entry packs the patch, the triangle and 3 flag bits into 64 bits)."""
    patch = np.asarray(patch)
    return len(F) < 2 ** 32 and (not len(patch) or 0 <= patch.min() <= patch.max() < 2 ** 29)


def self_intersections(V: np.ndarray, F: np.ndarray, patch: np.ndarray, cell: float, eps: float = 1e-9,
                       threads: int | None = None) -> int:
    """:func:`cityseam.surface.stitch.self_intersections` compiled (cscheck.cpp): the same rules and
    arithmetic, so the same count; raises OSError when the library is not built."""
    lib = _load()
    V = _coords("self_intersections", "V", np.ascontiguousarray(V, dtype=np.float64).reshape(-1, 3))
    F = _triangles(F, len(V))
    patch = np.ascontiguousarray(patch, dtype=np.int64).reshape(-1)
    if len(patch) != len(F):
        raise ValueError("one patch per triangle")
    if not self_intersections_fit(F, patch):
        raise ValueError("the compiled check takes up to 2^32 triangles and patches 0 .. 2^29 - 1")
    return int(lib.csm_self_intersections(len(F), _ptr(V), _ptr(F), _ptr(patch), float(cell), float(eps),
                                          _threads(threads)))


def edge_table(F: np.ndarray, n_vertices: int, threads: int | None = None) -> tuple[np.ndarray, int, int, int]:
    """The edge table of the triangles F (m,3) over n_vertices (cscheck.cpp): (the edges used by one
    triangle (b,2), sorted, u < v; the number of undirected edges; of those used more than twice;
    of directed edges used more than once), the same on any number of threads. Raises OSError when
    the library is not built."""
    lib = _load()
    F = _triangles(F, n_vertices)
    stats = np.zeros(4, dtype=np.int64)
    cap = 4096 + len(F) // 8
    while True:
        once = np.empty((cap, 2), dtype=np.int64)
        if lib.csm_edge_table(len(F), _ptr(F), int(n_vertices), _ptr(stats), _ptr(once), cap, _threads(threads)) < 0:
            raise ValueError("a vertex index is out of range")
        if stats[1] <= cap:
            return once[:stats[1]].copy(), int(stats[0]), int(stats[2]), int(stats[3])
        cap = int(stats[1])


def measures(V: np.ndarray, F: np.ndarray, threads: int | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`cityseam.core.geometry.triangle_measures` compiled (the same arithmetic, so the same bits):
    (areas, Qt, |n_z|) per triangle. Raises OSError when the library is not built."""
    lib = _load()
    V = np.ascontiguousarray(V, dtype=np.float64).reshape(-1, 3)
    F = _triangles(F, len(V))
    area, q, nz = np.empty(len(F)), np.empty(len(F)), np.empty(len(F))
    if len(F):
        lib.csm_measures(len(F), _ptr(V), _ptr(F), _ptr(area), _ptr(q), _ptr(nz), _threads(threads))
    return area, q, nz


def orient(V: np.ndarray, F: np.ndarray, dom: np.ndarray, up: np.ndarray, want: np.ndarray,
           threads: int | None = None) -> np.ndarray:
    """Which triangles :func:`cityseam.surface.stitch._orient` turns (cscheck.cpp), (m,) bool: a triangle of
    domain dom[k] with up[dom[k]] when its normal points down, any other when its normal is against
    want[dom[k]] (D,3). Raises OSError when the library is not built."""
    lib = _load()
    V = np.ascontiguousarray(V, dtype=np.float64).reshape(-1, 3)
    F = _triangles(F, len(V))
    up = np.ascontiguousarray(up, dtype=np.uint8).reshape(-1)
    want = np.ascontiguousarray(want, dtype=np.float64).reshape(-1, 3)
    dom = np.ascontiguousarray(dom, dtype=np.int64).reshape(-1)
    if len(dom) != len(F) or len(up) != len(want) or (len(dom) and (dom.min() < 0 or dom.max() >= len(up))):
        raise ValueError("one domain per triangle, one flag and one normal per domain")
    flip = np.zeros(len(F), dtype=np.uint8)
    if len(F):
        lib.csm_orient(len(F), _ptr(V), _ptr(F), _ptr(dom), _ptr(up), _ptr(want), _ptr(flip), _threads(threads))
    return flip.astype(bool)


def terrain_dev(V: np.ndarray, F: np.ndarray, z: np.ndarray, x0: float, y0: float, dx: float, dy: float,
                threads: int | None = None) -> np.ndarray:
    """:func:`cityseam.surface.stitch.terrain_fit`'s deviations compiled (the same points and arithmetic, so
    the same bits): |ground - plane| at each triangle's centroid, then at its three edge midpoints
    (4 m,), the ground being the grid z as in :func:`bilinear`. Raises OSError when not built."""
    lib = _load()
    V = _coords("terrain_dev", "V", np.ascontiguousarray(V, dtype=np.float64).reshape(-1, 3))
    F = _triangles(F, len(V))
    z = _coords("terrain_dev", "z", np.ascontiguousarray(z, dtype=np.float64))
    if z.ndim != 2 or z.size == 0:
        raise ValueError("z must be a non-empty 2D grid")
    _coords("terrain_dev", "the grid's origin and cell sizes", np.array([x0, y0, dx, dy], dtype=np.float64))
    dev = np.empty(4 * len(F))
    if len(F):
        lib.csm_terrain_dev(len(F), _ptr(V), _ptr(F), z.shape[0], z.shape[1], _ptr(z), float(x0), float(y0),
                            float(dx), float(dy), _ptr(dev), _threads(threads))
    return dev


def global_faces(tri: np.ndarray, tri_counts: np.ndarray, pt_counts: np.ndarray, gid: np.ndarray,
                 threads: int | None = None, out: np.ndarray = None) -> np.ndarray:
    """:func:`cityseam.surface.stitch._assemble`'s global triangles compiled (integers: the same result): the
    triangles tri (m,3) of consecutive domains (tri_counts rows each) whose points are consecutive
    in gid (pt_counts each); a local index i >= 0 of domain d becomes gid[first point of d + i], an
    entry -g-1 the global id g. out: a C-contiguous (m,3) int64 array to write them to (returned).
    Raises ValueError when a local index is outside its domain, OSError when the library is not
    built."""
    lib = _load()
    tri = np.ascontiguousarray(tri, dtype=np.int64).reshape(-1, 3)
    gid = np.ascontiguousarray(gid, dtype=np.int64).reshape(-1)
    tri_off = np.ascontiguousarray(np.concatenate([[0], np.cumsum(tri_counts)]), dtype=np.int64)
    pt_off = np.ascontiguousarray(np.concatenate([[0], np.cumsum(pt_counts)]), dtype=np.int64)
    if len(tri_off) != len(pt_off) or tri_off[-1] != len(tri) or pt_off[-1] != len(gid):
        raise ValueError("inconsistent domain counts")
    if out is None:
        F = np.empty((len(tri), 3), dtype=np.int64)
    elif out.shape != (len(tri), 3) or out.dtype != np.int64 or not out.flags.c_contiguous:
        raise ValueError("out: a C-contiguous (m,3) int64 array, one row per triangle")
    else:
        F = out
    if len(tri) and lib.csm_global_faces(len(tri_off) - 1, _ptr(tri_off), _ptr(pt_off), _ptr(tri), _ptr(gid), _ptr(F),
                                         _threads(threads)):
        raise ValueError("a triangle's local index is outside its domain")
    return F


def first_ids(g: np.ndarray, g_off: np.ndarray, n_points: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The points g (m,) of domains whose entries are g[g_off[d]:g_off[d + 1]], numbered within their
    domain by first appearance (cscheck.cpp): (local (m,), each domain's distinct points in that
    order (k,), their offsets (D+1,)). Raises ValueError when a point is outside [0, n_points),
    OSError when the library is not built."""
    lib = _load()
    g = np.ascontiguousarray(g, dtype=np.int64).reshape(-1)
    g_off = np.ascontiguousarray(g_off, dtype=np.int64).reshape(-1)
    if not len(g_off) or g_off[0] != 0 or g_off[-1] != len(g) or np.any(np.diff(g_off) < 0):
        raise ValueError("g_off: non-decreasing offsets from 0 to len(g)")
    local, ids = np.empty(len(g), dtype=np.int64), np.empty(len(g), dtype=np.int64)
    off = np.empty(len(g_off), dtype=np.int64)
    k = lib.csm_first_ids(len(g_off) - 1, _ptr(g_off), _ptr(g), int(n_points), _ptr(local), _ptr(ids), _ptr(off))
    if k < 0:
        raise ValueError("a point is outside [0, n_points)")
    return local, ids[:k].copy(), off


def project(X: np.ndarray, g: np.ndarray, d: np.ndarray, o: np.ndarray, u: np.ndarray, v: np.ndarray,
            threads: int | None = None) -> np.ndarray:
    """:func:`cityseam.surface.stitch._project` compiled: the points X[g] (n,3) in the planes of their faces d
    (n,), rows of o, u, v (f,3): ((p - o) . u, (p - o) . v) (n,2) with the bits of
    cityseam.core.geometry.row_dots; a point with d < 0 keeps its x, y. Raises OSError when not built."""
    lib = _load()
    X = np.ascontiguousarray(X, dtype=np.float64).reshape(-1, 3)
    g = np.ascontiguousarray(g, dtype=np.int64).reshape(-1)
    d = np.ascontiguousarray(d, dtype=np.int64).reshape(-1)
    o, u, v = (np.ascontiguousarray(a, dtype=np.float64).reshape(-1, 3) for a in (o, u, v))
    if len(d) != len(g) or not (len(o) == len(u) == len(v)):
        raise ValueError("inconsistent point or face arrays")
    if len(g) and (g.min() < 0 or g.max() >= len(X) or d.max() >= len(o)):
        raise ValueError("a point or face index is out of range")
    out = np.empty((len(g), 2))
    if len(g):
        lib.csm_project(len(g), _ptr(X), _ptr(g), _ptr(d), _ptr(o), _ptr(u), _ptr(v), _ptr(out), _threads(threads))
    return out


def lift(uv: np.ndarray, d: np.ndarray, o: np.ndarray, u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """:func:`cityseam.surface.stitch._lift` for planar faces compiled (the same arithmetic, so the same
    bits): o[d] + uv[:, 0] u[d] + uv[:, 1] v[d] (n,3) for the points uv (n,2) of the faces d (n,),
    rows of o, u, v (f,3). Raises OSError when not built."""
    lib = _load()
    uv = np.ascontiguousarray(uv, dtype=np.float64).reshape(-1, 2)
    d = np.ascontiguousarray(d, dtype=np.int64).reshape(-1)
    o, u, v = (np.ascontiguousarray(a, dtype=np.float64).reshape(-1, 3) for a in (o, u, v))
    if len(d) != len(uv) or not (len(o) == len(u) == len(v)):
        raise ValueError("inconsistent face arrays")
    if len(d) and (d.min() < 0 or d.max() >= len(o)):
        raise ValueError("a point's face index is out of range")
    out = np.empty((len(uv), 3))
    if len(uv):
        lib.csm_lift(len(uv), _ptr(uv), _ptr(d), _ptr(o), _ptr(u), _ptr(v), _ptr(out))
    return out


def bilinear(z: np.ndarray, x0: float, y0: float, dx: float, dy: float, xy: np.ndarray) -> np.ndarray:
    """:meth:`cityseam.ingest.dem.Ground.sample` compiled (the same clamping and arithmetic, so the
    same bits): the grid z (ny, nx) at the points xy (n,2). Raises OSError when not built."""
    lib = _load()
    z = _coords("bilinear", "z", np.ascontiguousarray(z, dtype=np.float64))
    xy = _coords("bilinear", "xy", np.ascontiguousarray(xy, dtype=np.float64).reshape(-1, 2))
    if z.ndim != 2 or z.size == 0:
        raise ValueError("z must be a non-empty 2D grid")
    _coords("bilinear", "the grid's origin and cell sizes", np.array([x0, y0, dx, dy], dtype=np.float64))
    out = np.empty(len(xy))
    lib.csm_bilinear(z.shape[0], z.shape[1], _ptr(z), float(x0), float(y0), float(dx), float(dy), len(xy), _ptr(xy),
                     _ptr(out))
    return out


def raster(xyz: np.ndarray, F: np.ndarray, rgb: np.ndarray, width: int, height: int, ss: int = 3,
           edge_px: float = 0.0, edge_shade: float = 1.0, threads: int | None = None) -> np.ndarray:
    """Draw triangles with a z-buffer (csraster.cpp): (height, width, 3) uint8 RGB, white where none is.

    xyz (n,3): the vertices in output pixels (x right, y down, pixel (i, j) covering [i, i+1) x
    [j, j+1)) and their depth (larger = farther, linear over a triangle); F (m,3) vertex indices,
    either winding (cull before); rgb (m,3) the triangles' colours, uint8 or floats in [0, 1].
    Each pixel is the mean of ss x ss samples; a sample within edge_px output pixels of its
    triangle's edge gets edge_shade x the colour. The image is drawn in bands of rows on up to
    ``threads`` threads (the same picture on any number). Raises OSError when the library is not built."""
    lib = _load()
    xyz = np.ascontiguousarray(xyz, dtype=np.float64).reshape(-1, 3)
    F = _triangles(F, len(xyz))
    rgb = np.asarray(rgb)
    if rgb.dtype != np.uint8:
        rgb = np.rint(np.clip(np.asarray(rgb, dtype=np.float64), 0.0, 1.0) * 255.0).astype(np.uint8)
    rgb = np.ascontiguousarray(rgb).reshape(-1, 3)
    if len(rgb) != len(F):
        raise ValueError("one colour per triangle")
    width, height = int(width), int(height)
    if width <= 0 or height <= 0:
        raise ValueError("the image needs a positive width and height")
    out = np.empty((height, width, 3), dtype=np.uint8)
    if lib.csm_raster(len(xyz), _ptr(xyz), len(F), _ptr(F), _ptr(rgb), width, height, int(ss), float(edge_px),
                      float(edge_shade), _threads(threads), _ptr(out)) < 0:
        raise MemoryError("csm_raster: out of memory")
    return out


class SizeField:
    """h(q) = min(hmax, min_i(w_i + grading |q - p_i|)) over weighted 3D points, exactly (a k-d tree
    searched by branch and bound), on all cores. Raises OSError when the library is not built."""

    def __init__(self, points: np.ndarray, weights: np.ndarray, threads: int | None = None):
        self._lib = _load()
        self._p = _coords("SizeField", "points", np.ascontiguousarray(points, dtype=np.float64).reshape(-1, 3))
        self._w = _not_nan("SizeField", "weights", np.ascontiguousarray(weights, dtype=np.float64).reshape(-1))
        if len(self._p) != len(self._w):
            raise ValueError("one weight per point")
        self._handle = self._lib.csm_size_new(len(self._p), _ptr(self._p), _ptr(self._w), _threads(threads))

    def add(self, points: np.ndarray, weights: np.ndarray, threads: int | None = None) -> None:
        """More weighted points (replacing those of an earlier add): the field is then the minimum
        over all of them, the same values as one field of all the points."""
        p = _coords("SizeField.add", "points", np.ascontiguousarray(points, dtype=np.float64).reshape(-1, 3))
        w = _not_nan("SizeField.add", "weights", np.ascontiguousarray(weights, dtype=np.float64).reshape(-1))
        if len(p) != len(w):
            raise ValueError("one weight per point")
        self._lib.csm_size_add(self._handle, len(p), _ptr(p), _ptr(w), _threads(threads))

    def __call__(self, q: np.ndarray, grading: float, hmax: float, threads: int | None = None) -> np.ndarray:
        q = _coords("SizeField", "q", np.ascontiguousarray(q, dtype=np.float64).reshape(-1, 3))
        out = np.empty(len(q))
        if len(q):
            self._lib.csm_size_query(self._handle, len(q), _ptr(q), float(grading), float(hmax), _ptr(out),
                                     _threads(threads))
        return out

    def __del__(self):
        handle, self._handle = getattr(self, "_handle", None), None
        if handle:
            self._lib.csm_size_free(handle)
