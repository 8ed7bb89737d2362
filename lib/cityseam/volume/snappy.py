"""The "snappy" volume-mesh engine: hex-dominant meshes made by OpenFOAM's blockMesh + snappyHexMesh.

Stage: ... -> domain -> **volume mesh** (``[mesh] engine = "snappy"``) -> export.

From the closed domain boundary (:func:`cityseam.domain.close_domain`: a Surface whose patches are
terrain, buildings or building_<id>, inlet, outlet, side_left, side_right or sides, top) this module
writes an OpenFOAM case folder and runs its ``Allmesh`` script:

* ``system/blockMeshDict``: one hex block of cells no larger than ``max_size``, aligned with the wind
  for a rectangular domain (its axes are the inlet's inward normal, its left normal and z) or the
  bounding box of a round domain, a non-round fraction of a cell larger than the domain on every side
  so that the domain surface cuts the background cells instead of lying on their faces. The block's
  own patch (``background``) is removed by snapping: every final patch comes from the STL files;
* ``constant/triSurface/<patch>.stl``: one ASCII STL per patch (the solid named after the patch), and
  ``system/surfaceFeatureExtractDict``: their feature edges (:data:`FEATURE_INCLUDED_ANGLE`, plus the
  open edges of each file, which are exactly the lines where two patches meet);
* ``system/snappyHexMeshDict``: refinement level ``round(log2(max_size / size))`` on the buildings
  (``building_size``) and the terrain (``terrain_size``), level 0 on the outer boundary, a distance
  region around the buildings, feature-edge refinement, ``locationInMesh`` from :func:`location_in_mesh`,
  ``boundary_layers`` prism layers of first height ``first_layer`` on terrain and buildings, and the
  quality controls of :data:`QUALITY`;
* ``system/decomposeParDict``: scotch over ``[mesh] processors`` ranks;
* ``Allmesh``: blockMesh -> surfaceFeatureExtract -> (processors > 1: decomposePar -> mpirun -np N
  snappyHexMesh -parallel -overwrite -> reconstructParMesh -constant; otherwise snappyHexMesh -overwrite)
  -> checkMesh, one log per step (log.<step>). ``./Allmesh -decomposed`` keeps the decomposed mesh.

The result is a :class:`FoamMesh`: the polyMesh folder of the run, its patches, cells by type, the
checkMesh figures, the layer coverage per patch from snappyHexMesh's log and the wall time per step.
Coordinates are CitySeam's local frame (m).
"""
from __future__ import annotations

import math
import os
import re
import shutil
import signal
import subprocess
import tempfile
import time
import weakref
from dataclasses import dataclass, field
from typing import Optional

import numpy as np

from cityseam.core.model import Cancelled, CancelToken, CitySeamError, Surface, no_progress
from cityseam.domain import patch_type

FEATURE_INCLUDED_ANGLE = 150.0
"""surfaceFeatureExtract includedAngle (deg): an edge whose two faces meet at less than this angle (their
normals differ by more than 30 deg) is a feature edge: the eaves and wall corners of buildings (90 deg),
not the gentle folds of a DEM terrain."""
PAD_FRACTION = 0.6366
"""The background block extends this fraction of a cell (about 2/pi, not a dyadic fraction) beyond the
domain on every side: no domain plane lies on a background or refined cell face, and the outermost cells
have their centres outside the domain, so that castellation removes them and the cells kept are cut by the
domain's own sides and top (snapped onto them) rather than bounded by the block's faces."""
REGION_CELLS = 4
"""Width, in building cells, of the band around the buildings refined to the building level (and the same
width again, in cells twice as large, at one level less)."""
LAYER_EXPANSION = 1.2
"""Thickness ratio of successive prism layers."""
QUALITY = {
    # snappyHexMesh's mesh-quality controls (the values of OpenFOAM's caseDicts/meshQualityDict, the
    # tutorials' defaults): a snapping or layer step that would break one of them is undone locally
    "maxNonOrtho": 65,            # deg: face non-orthogonality (the solver's non-orthogonal correction copes up to ~70)
    "maxBoundarySkewness": 20,
    "maxInternalSkewness": 4,
    "maxConcave": 80,             # deg: face concavity
    "minVol": 1e-13,              # m^3: smallest cell volume (no inverted cells)
    "minTetQuality": 1e-15,       # positive: every face-decomposition tet valid (needed by particle tracking)
    "minArea": -1,                # no face-area limit
    "minTwist": 0.02,
    "minDeterminant": 0.001,
    "minFaceWeight": 0.05,        # interpolation weight of a face between its cells (0.5: uniform)
    "minVolRatio": 0.01,          # volume ratio of neighbouring cells
    "minTriangleTwist": -1,
    "nSmoothScale": 4,
    "errorReduction": 0.75,
}
STEPS = ("blockMesh", "surfaceFeatureExtract", "decomposePar", "snappyHexMesh", "reconstructParMesh", "checkMesh")
_PHASES = (("Shrinking and layer addition phase", "layers", 0.75), ("Morphing phase", "snapping", 0.5),
           ("Refinement phase", "castellating", 0.1))
_STEP_FRACTION = {"blockMesh": 0.01, "surfaceFeatureExtract": 0.04, "decomposePar": 0.07, "snappyHexMesh": 0.1,
                  "reconstructParMesh": 0.9, "checkMesh": 0.95}


def foam_available() -> Optional[str]:
    """The registry's availability check: None when OpenFOAM (snappyHexMesh) and mpirun can be used."""
    from cityseam.export.openfoam_case import foam_bashrc

    if foam_bashrc() is None:
        return "OpenFOAM is not installed (no etc/bashrc found; Debian package 'openfoam')"
    return None


# ----------------------------------------------------------------------------------------------
# the background block

@dataclass
class Block:
    """The background hex block: origin (3,) m, axes (3,3) unit rows (along, across, up), cells (3,) int
    per axis, cell (3,) m edge lengths. A point p has block coordinates (p - origin) @ axes.T / cell,
    in cells."""

    origin: np.ndarray
    axes: np.ndarray
    cells: np.ndarray
    cell: np.ndarray

    def corners(self) -> np.ndarray:
        """The 8 corners (8,3) m in blockMesh's order (bottom face counter-clockwise, then the top)."""
        L = self.cells * self.cell
        ijk = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [0, 0, 1], [1, 0, 1], [1, 1, 1], [0, 1, 1]], float)
        return self.origin + (ijk * L) @ self.axes

    def to_cells(self, p: np.ndarray) -> np.ndarray:
        """Block coordinates (in background cells) of points p (...,3)."""
        return ((np.asarray(p, float) - self.origin) @ self.axes.T) / self.cell


def domain_axes(closed: Surface) -> np.ndarray:
    """(3,3) unit rows: the flow direction, its left normal and z. The flow direction is the inlet patch's
    inward normal (area-weighted, horizontal part) for a rectangular domain; x for a round one (no inlet)."""
    V, F = np.asarray(closed.vertices, float), np.asarray(closed.faces, np.int64)
    w = np.array([1.0, 0.0])
    if "inlet" in closed.patch_names:
        f = F[np.asarray(closed.patch) == closed.patch_names.index("inlet")]
        nrm = np.cross(V[f[:, 1]] - V[f[:, 0]], V[f[:, 2]] - V[f[:, 0]]).sum(axis=0)[:2]
        if np.linalg.norm(nrm) > 0:
            w = -nrm / np.linalg.norm(nrm)  # the boundary faces out of the fluid: the inlet's normal is upwind
            w = np.round(w, 12) + 0.0
            w /= np.linalg.norm(w)
    return np.array([[w[0], w[1], 0.0], [-w[1], w[0], 0.0], [0.0, 0.0, 1.0]])


def _off_grid(frac: np.ndarray, levels: int, margin: float = 0.02) -> bool:
    """True when fractions of a cell (any shape) lie at least ``margin`` of a cell away from every face of
    the cells refined 0..levels times (the faces at multiples of 2^-level)."""
    for k in range(levels + 1):
        f = np.mod(np.asarray(frac, float) * 2 ** k, 1.0)
        if np.any(np.minimum(f, 1.0 - f) < margin):
            return False
    return True


BLOCK_PATCHES = ("inlet", "outlet", "side_left", "side_right", "top")
"""The patches of a rectangular domain that are faces of the background block (named in blockMeshDict):
its planar sides and top are never snapped; only terrain and buildings come from the STL files."""


def is_rectangular(closed: Surface) -> bool:
    """True for a rectangular domain (inlet, outlet, side_left, side_right, top patches), False for a round one."""
    return all(n in closed.patch_names for n in BLOCK_PATCHES)


def background_block(closed: Surface, max_size: float, levels: int = 0) -> Block:
    """The background block: cells <= max_size; its top is the domain's top and its bottom lies a
    non-dyadic fraction of a cell (:data:`PAD_FRACTION`, nudged so that a flat terrain is off every cell
    face up to ``levels`` refinements) below the lowest terrain point. A rectangular domain's block is the
    domain's box, aligned with the wind (its side faces are the inlet, outlet and side patches); a round
    domain's block is its bounding box, PAD_FRACTION of a cell larger on every side, cut by the "sides" STL."""
    axes = domain_axes(closed)
    q = np.asarray(closed.vertices, float) @ axes.T
    lo, hi = q.min(axis=0), q.max(axis=0)
    size = hi - lo
    rect = is_rectangular(closed)
    pad_lo = np.array([0.0, 0.0, PAD_FRACTION * max_size]) if rect else np.full(3, PAD_FRACTION * max_size)
    pad_hi = np.zeros(3) if rect else np.array([PAD_FRACTION * max_size] * 2 + [0.0])
    for _ in range(200):
        cells = np.maximum(1, np.ceil((size + pad_lo + pad_hi) / max_size)).astype(int)
        cell = (size + pad_lo + pad_hi) / cells
        ok = _off_grid(pad_lo[2] / cell[2], levels)
        if not rect:
            ok = ok and _off_grid(pad_lo[:2] / cell[:2], levels) and _off_grid((pad_lo + size)[:2] / cell[:2], levels)
        if ok:
            break
        pad_lo = pad_lo * 1.0173
        if not rect:
            pad_hi[:2] = pad_lo[:2]
    origin = (lo - pad_lo) @ axes
    return Block(origin=origin, axes=axes, cells=cells, cell=cell)


def block_mesh_dict(block: Block, rectangular: bool) -> str:
    """The text of system/blockMeshDict (without its header) for one hex block. Its faces are the domain's
    inlet (along-wind min), outlet, side_right (across min), side_left, top for a rectangular domain, its top
    for a round one; the rest (the bottom under the terrain, the round domain's box sides) is ``background``,
    which snappyHexMesh empties (the cells outside the fluid are removed) and CitySeam then drops."""
    pts = "\n".join(f"    ({p[0]:.9g} {p[1]:.9g} {p[2]:.9g})" for p in block.corners())
    nx, ny, nz = (int(n) for n in block.cells)
    faces = {"bottom": "(0 3 2 1)", "top": "(4 5 6 7)", "right": "(0 1 5 4)", "outlet": "(1 2 6 5)",
             "left": "(2 3 7 6)", "inlet": "(3 0 4 7)"}
    if rectangular:
        groups = {"inlet": ["inlet"], "outlet": ["outlet"], "side_right": ["right"], "side_left": ["left"],
                  "top": ["top"], "background": ["bottom"]}
    else:
        groups = {"top": ["top"], "background": ["bottom", "right", "outlet", "left", "inlet"]}
    bnd = "".join(f"    {name}\n    {{\n        type {patch_type(name) if name != 'background' else 'patch'};\n"
                  "        faces\n        (\n" + "".join(f"            {faces[k]}\n" for k in keys)
                  + "        );\n    }\n" for name, keys in groups.items())
    return (f"scale 1;\n\nvertices\n(\n{pts}\n);\n\nblocks\n(\n    hex (0 1 2 3 4 5 6 7) ({nx} {ny} {nz}) "
            f"simpleGrading (1 1 1)\n);\n\nedges ();\n\nboundary\n(\n{bnd});\n\nmergePatchPairs ();\n")


# ----------------------------------------------------------------------------------------------
# locationInMesh

def point_in_fluid(closed: Surface, p) -> bool:
    """True when point p (3,) m is inside the closed, outward-oriented boundary: a vertical ray upward from
    p crosses it an odd number of times. Raises CitySeamError when p lies on a face's projection edge
    (the parity would be ambiguous); move p by a small non-round amount then."""
    V, F = np.asarray(closed.vertices, float), np.asarray(closed.faces, np.int64)
    p = np.asarray(p, float)
    a, b, c = V[F[:, 0]], V[F[:, 1]], V[F[:, 2]]
    lo, hi = np.minimum(np.minimum(a, b), c), np.maximum(np.maximum(a, b), c)
    near = (lo[:, 0] <= p[0]) & (hi[:, 0] >= p[0]) & (lo[:, 1] <= p[1]) & (hi[:, 1] >= p[1]) & (hi[:, 2] > p[2])
    a, b, c = a[near], b[near], c[near]
    det = (b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (c[:, 0] - a[:, 0]) * (b[:, 1] - a[:, 1])
    flat = np.abs(det) > 1e-12  # vertical faces: the vertical ray runs along them, never through
    a, b, c, det = a[flat], b[flat], c[flat], det[flat]
    l1 = ((p[0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (c[:, 0] - a[:, 0]) * (p[1] - a[:, 1])) / det
    l2 = ((b[:, 0] - a[:, 0]) * (p[1] - a[:, 1]) - (p[0] - a[:, 0]) * (b[:, 1] - a[:, 1])) / det
    l0 = 1.0 - l1 - l2
    lam = np.stack([l0, l1, l2], axis=1)
    inside = np.all(lam >= -1e-12, axis=1)
    if np.any(inside & np.any(np.abs(lam) <= 1e-9, axis=1)):
        raise CitySeamError(f"locationInMesh {np.round(p, 3).tolist()}: the vertical ray meets a face edge")
    z = l0 * a[:, 2] + l1 * b[:, 2] + l2 * c[:, 2]
    return bool(np.count_nonzero(inside & (z > p[2])) % 2 == 1)


def surface_distance(closed: Surface, p) -> float:
    """Distance (m) from point p (3,) to the nearest triangle of the surface."""
    V, F = np.asarray(closed.vertices, float), np.asarray(closed.faces, np.int64)
    p = np.asarray(p, float)
    a, b, c = V[F[:, 0]], V[F[:, 1]], V[F[:, 2]]
    n = np.cross(b - a, c - a)
    nn = np.linalg.norm(n, axis=1)
    ok = nn > 0
    n_unit = n[ok] / nn[ok, None]
    d_plane = np.einsum("ij,ij->i", p - a[ok], n_unit)
    proj = p - d_plane[:, None] * n_unit
    # the projection inside the triangle: the distance to its plane
    ins = np.ones(len(proj), bool)
    for u, v in ((a[ok], b[ok]), (b[ok], c[ok]), (c[ok], a[ok])):
        ins &= np.einsum("ij,ij->i", np.cross(v - u, proj - u), n_unit) >= 0
    best = np.abs(d_plane[ins]).min() if ins.any() else np.inf
    # otherwise the nearest point is on an edge
    for u, v in ((a, b), (b, c), (c, a)):
        e = v - u
        t = np.clip(np.einsum("ij,ij->i", p - u, e) / np.maximum(np.einsum("ij,ij->i", e, e), 1e-300), 0.0, 1.0)
        best = min(best, float(np.linalg.norm(u + t[:, None] * e - p, axis=1).min()))
    return float(best)


def check_location(closed: Surface, p, block: Block, levels: int, clearance: float,
                   source: str = "[mesh]") -> None:
    """Raise CitySeamError unless p (3,) is a safe locationInMesh: inside the fluid (not inside a building,
    not outside the domain), at least ``clearance`` m from every face, and off every face of the background
    cells refined up to ``levels`` times (so also off every processor boundary, which runs along cell faces)."""
    where = np.round(np.asarray(p, float), 3).tolist()
    if not point_in_fluid(closed, p):
        raise CitySeamError(f"{source} locationInMesh {where}: outside the fluid (inside a building, under the "
                            "terrain or outside the domain)")
    d = surface_distance(closed, p)
    if d < clearance:
        raise CitySeamError(f"{source} locationInMesh {where}: {d:.3g} m from the surface (on or next to a face; "
                            f"at least {clearance:.3g} m needed)")
    if not _off_grid(block.to_cells(p), levels):
        raise CitySeamError(f"{source} locationInMesh {where}: on a face of the background mesh (refined "
                            f"{levels} times) or of a processor boundary")


def location_in_mesh(closed: Surface, block: Block, levels: int, source: str = "[mesh]") -> np.ndarray:
    """A point (3,) m in the open fluid, connected to the whole domain: above every building and terrain
    point, below the top, away from the sides, and a non-dyadic fraction of a cell off every cell face.

    It is never in a courtyard (a courtyard closed by buildings can be cut off from the rest of the fluid by
    castellation; snappyHexMesh would keep the courtyard and drop the city). Each candidate is checked by
    :func:`check_location` (parity test against the closed surface, clearance of one background cell).
    Raises CitySeamError when no candidate passes (a domain lower than two background cells above the
    highest building).
    """
    V = np.asarray(closed.vertices, float)
    P = np.asarray(closed.patch)
    top = closed.patch_names.index("top") if "top" in closed.patch_names else -1
    F = np.asarray(closed.faces, np.int64)
    ground = np.unique(F[P != top]) if top >= 0 else np.arange(len(V))
    sides = {"inlet", "outlet", "side_left", "side_right", "sides"}
    below = [i for i, n in enumerate(closed.patch_names) if n not in sides and i != top]
    z_high = float(V[np.unique(F[np.isin(P, below)]), 2].max()) if below else float(V[ground, 2].max())
    z_top = float(V[:, 2].max())
    q = V @ block.axes.T
    lo, hi = q.min(axis=0), q.max(axis=0)
    clearance = float(block.cell.max())
    tried = []
    for ta, tc, tz in ((0.2, 0.5, 0.5), (0.5, 0.5, 0.5), (0.1, 0.5, 0.4), (0.3, 0.4, 0.6), (0.5, 0.5, 0.3),
                       (0.5, 0.5, 0.7), (0.15, 0.55, 0.5)):
        along = lo[0] + ta * (hi[0] - lo[0])
        across = lo[1] + tc * (hi[1] - lo[1])
        z = z_high + tz * (z_top - z_high)
        p = np.array([along, across, z]) @ block.axes
        u = block.to_cells(p)
        for frac in (0.6180339887, 0.4142135624, 0.7071067812, 0.3183098862):
            uu = np.floor(u) + frac
            cand = block.origin + (uu * block.cell) @ block.axes
            try:
                check_location(closed, cand, block, levels, clearance, source)
                return cand
            except CitySeamError as exc:
                tried.append(str(exc).split(": ", 1)[-1])
    raise CitySeamError(f"{source}: no safe locationInMesh found above the buildings and below the top "
                        f"({z_high:.1f} to {z_top:.1f} m) at {clearance:.3g} m from the surface: "
                        + "; ".join(tried[:3]))


# ----------------------------------------------------------------------------------------------
# the case

def refinement_level(max_size: float, size: float) -> int:
    """The snappyHexMesh refinement level that makes cells of about ``size`` from background cells of
    ``max_size``: round(log2(max_size / size)), at least 0."""
    return max(0, int(round(math.log2(max_size / size))))


def _header(cls: str, obj: str, location: str) -> str:
    return ("FoamFile\n{\n    version     2.0;\n    format      ascii;\n"
            f"    class       {cls};\n    location    \"{location}\";\n    object      {obj};\n}}\n\n")


def _write(case: str, rel: str, body: str, cls: str = "dictionary") -> str:
    path = os.path.join(case, rel)
    os.makedirs(os.path.dirname(path), exist_ok=True)
    folder, name = os.path.split(rel)
    with open(path, "w", encoding="utf-8", newline="\n") as fh:
        fh.write(_header(cls, name, folder) + body)
    return path


def terrain_skirt(closed: Surface, width: float) -> tuple[np.ndarray, np.ndarray]:
    """A strip of triangles (t,3,3) m continuing the terrain ``width`` m horizontally out of a rectangular
    domain, across each terrain edge that meets a side patch (along that side face's outward normal).

    The terrain then crosses the block's side faces instead of ending on them, so that the cells at the foot
    of the sides are cut by it like any others (no leak under the terrain). Returns (triangles, empty)."""
    V, F, P = np.asarray(closed.vertices, float), np.asarray(closed.faces, np.int64), np.asarray(closed.patch)
    names = list(closed.patch_names)
    ti = names.index("terrain")
    side_ids = [names.index(n) for n in BLOCK_PATCHES[:4] if n in names]
    e = np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]])
    fid = np.tile(np.arange(len(F)), 3)
    key = np.sort(e, axis=1)
    order = np.lexsort((key[:, 1], key[:, 0]))
    key, fid, e = key[order], fid[order], e[order]
    same = np.all(key[1:] == key[:-1], axis=1)
    i = np.nonzero(same)[0]
    f1, f2 = fid[i], fid[i + 1]
    tris = []
    for a_f, b_f, k in ((f1, f2, i), (f2, f1, i + 1)):
        m = (P[a_f] == ti) & np.isin(P[b_f], side_ids)
        if not m.any():
            continue
        sf = F[b_f[m]]
        n = np.cross(V[sf[:, 1]] - V[sf[:, 0]], V[sf[:, 2]] - V[sf[:, 0]])[:, :2]
        n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)
        off = np.column_stack([n * width, np.zeros(len(n))])
        a, b = V[e[k[m], 0]], V[e[k[m], 1]]
        tris.append(np.stack([a, b, b + off], axis=1))
        tris.append(np.stack([a, b + off, a + off], axis=1))
    return (np.concatenate(tris) if tris else np.zeros((0, 3, 3))), np.zeros(0)


def write_stl(closed: Surface, tri_dir: str, skirt: float = 0.0) -> dict[str, str]:
    """One ASCII STL per patch that snappyHexMesh snaps to, in ``tri_dir`` (the solid named after the patch,
    normals out of the fluid): terrain and buildings, and a round domain's sides (a rectangular domain's
    sides and top, and every domain's top, are faces of the background block). ``skirt`` > 0 extends a
    rectangular domain's terrain that far out of it (:func:`terrain_skirt`). Returns patch word -> file."""
    from cityseam.export.mesh import patch_words

    V, F, P = np.asarray(closed.vertices, float), np.asarray(closed.faces, np.int64), np.asarray(closed.patch)
    os.makedirs(tri_dir, exist_ok=True)
    rect = is_rectangular(closed)
    files = {}
    for i, (name, word) in enumerate(zip(closed.patch_names, patch_words(list(closed.patch_names)))):
        f = F[P == i]
        if not len(f) or name == "top" or (rect and name in BLOCK_PATCHES):
            continue
        tri = V[f]
        if name == "terrain" and rect and skirt > 0:
            tri = np.concatenate([tri, terrain_skirt(closed, skirt)[0]])
        a, b, c = tri[:, 0], tri[:, 1], tri[:, 2]
        n = np.cross(b - a, c - a)
        n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)
        rows = np.concatenate([n, a, b, c], axis=1)
        facet = ("facet normal %.7g %.7g %.7g\n outer loop\n  vertex %.9g %.9g %.9g\n  vertex %.9g %.9g %.9g\n"
                 "  vertex %.9g %.9g %.9g\n endloop\nendfacet\n")
        with open(os.path.join(tri_dir, f"{word}.stl"), "w", encoding="ascii", newline="\n") as fh:
            fh.write(f"solid {word}\n")
            for k in range(0, len(rows), 20000):
                part = rows[k:k + 20000]
                fh.write((facet * len(part)) % tuple(part.ravel().tolist()))
            fh.write(f"endsolid {word}\n")
        files[word] = f"{word}.stl"
    return files


def snappy_dict(files: dict[str, str], levels: dict[str, int], location: np.ndarray, cfg_mesh: dict,
                region_cell: float) -> str:
    """The text of system/snappyHexMeshDict (without header). files: patch word -> STL file name; levels:
    patch word -> refinement level; region_cell: the building cell size (m) for the distance region."""
    nlay = int(cfg_mesh.get("boundary_layers", 0))
    walls = [w for w in files if patch_type(w) == "wall"]
    builds = [w for w in walls if w != "terrain"]
    geometry = "".join(f"    {w}\n    {{\n        type triSurfaceMesh;\n        file \"{f}\";\n    }}\n"
                       for w, f in files.items())
    feats = "".join(f"        {{ file \"{os.path.splitext(f)[0]}.eMesh\"; level {levels[w]}; }}\n"
                    for w, f in files.items())
    surfs = "".join(f"        {w}\n        {{\n            level ({levels[w]} {levels[w]});\n"
                    f"            patchInfo {{ type {patch_type(w)}; }}\n        }}\n" for w in files)
    lb = max((levels[w] for w in builds), default=0)
    d1, d2 = REGION_CELLS * region_cell, 3 * REGION_CELLS * region_cell
    regions = "".join(f"        {w}\n        {{\n            mode distance;\n"
                      f"            levels (({d1:.6g} {lb}) ({d2:.6g} {max(lb - 1, 0)}));\n        }}\n"
                      for w in builds if lb > 0)
    first = float(cfg_mesh.get("first_layer", 0.2))
    layers = "".join(f"        {w} {{ nSurfaceLayers {nlay}; }}\n" for w in walls)
    quality = "".join(f"    {k} {v:g};\n" for k, v in QUALITY.items())
    x, y, z = (f"{v:.9g}" for v in location)
    return f"""castellatedMesh true;
snap            true;
addLayers       {"true" if nlay > 0 else "false"};

geometry
{{
{geometry}}}

castellatedMeshControls
{{
    maxLocalCells       10000000;
    maxGlobalCells      500000000;
    minRefinementCells  0;
    maxLoadUnbalance    0.10;
    nCellsBetweenLevels 3;
    features
    (
{feats}    );
    refinementSurfaces
    {{
{surfs}    }}
    resolveFeatureAngle 30;
    refinementRegions
    {{
{regions}    }}
    // in the open fluid above the buildings, off every cell face (cityseam.volume.snappy.location_in_mesh)
    locationInMesh ({x} {y} {z});
    allowFreeStandingZoneFaces true;
}}

snapControls
{{
    nSmoothPatch    3;
    tolerance       2.0;
    nSolveIter      30;
    nRelaxIter      5;
    nFeatureSnapIter 10;
    implicitFeatureSnap false;
    explicitFeatureSnap true;
    multiRegionFeatureSnap false;
}}

addLayersControls
{{
    relativeSizes   false;
    layers
    {{
{layers}    }}
    firstLayerThickness {first:.6g};
    expansionRatio  {LAYER_EXPANSION:g};
    minThickness    {0.1 * first:.6g};
    nGrow           0;
    featureAngle    120;
    slipFeatureAngle 30;
    nRelaxIter      5;
    nSmoothSurfaceNormals 1;
    nSmoothNormals  3;
    nSmoothThickness 10;
    maxFaceThicknessRatio 0.5;
    maxThicknessToMedialRatio 0.3;
    minMedialAxisAngle 90;
    nBufferCellsNoExtrude 0;
    nLayerIter      50;
}}

meshQualityControls
{{
{quality}    relaxed
    {{
        maxNonOrtho 75;
    }}
}}

writeFlags ();
mergeTolerance 1e-6;
"""


ALLMESH = r"""#!/bin/bash
# Mesh the CitySeam domain with snappyHexMesh (written by CitySeam; OpenFOAM v1912 or later).
#   ./Allmesh              blockMesh, surfaceFeatureExtract, snappyHexMesh (in parallel when
#                          numberOfSubdomains in system/decomposeParDict > 1), reconstructParMesh, checkMesh
#   ./Allmesh -decomposed  keep the decomposed mesh (processor*/) for a parallel solve: no reconstruction
# MPIRUN_ARGS: extra mpirun options, e.g. MPIRUN_ARGS="--hostfile hosts" for several nodes.
# One log per step: log.<step>.
cd "${0%/*}" || exit 1
if ! command -v snappyHexMesh >/dev/null 2>&1 || [ -z "$WM_PROJECT_DIR" ]; then
    for rc in /usr/share/openfoam/etc/bashrc /usr/lib/openfoam/openfoam/etc/bashrc /opt/openfoam/etc/bashrc; do
        [ -f "$rc" ] && { source "$rc" >/dev/null 2>&1; break; }
    done
fi
# Open MPI refuses to run as root unless told it may (containers, CI)
export OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1
keep=0
[ "$1" = "-decomposed" ] && keep=1
NP=$(foamDictionary -entry numberOfSubdomains -value system/decomposeParDict 2>/dev/null || echo 1)

step() {
    local name=$1; shift
    echo "step $name"
    local t0; t0=$(date +%s.%N)
    "$@" > "log.$name" 2>&1
    local rc=$?
    echo "done $name $rc $(awk -v a="$t0" -v b="$(date +%s.%N)" 'BEGIN { printf "%.3f", b - a }')"
    if [ $rc -ne 0 ]; then echo "failed $name (exit code $rc): see log.$name"; exit 1; fi
}

step blockMesh blockMesh
step surfaceFeatureExtract surfaceFeatureExtract
if [ "$NP" -gt 1 ]; then
    if ! decomposePar -force > log.decomposePar 2>&1; then
        if grep -q "dummy scotchDecomp" log.decomposePar; then
            # an OpenFOAM built without scotch (Debian's): the hierarchical split of decomposeParDict
            echo "note decomposePar: this OpenFOAM has no scotch library; decomposed with method hierarchical"
            foamDictionary -entry method -set hierarchical system/decomposeParDict > /dev/null
        fi
    fi
    step decomposePar decomposePar -force
    step snappyHexMesh mpirun -np "$NP" $MPIRUN_ARGS snappyHexMesh -parallel -overwrite
    if [ $keep -eq 1 ]; then
        step checkMesh mpirun -np "$NP" $MPIRUN_ARGS checkMesh -parallel -constant
        exit 0
    fi
    step reconstructParMesh reconstructParMesh -constant
else
    step snappyHexMesh snappyHexMesh -overwrite
fi
step checkMesh checkMesh -constant
"""


def _slabs(block: Block, nproc: int) -> str:
    """hierarchicalCoeffs n: ``nproc`` slabs along the global axis (x or y) where the block is longest."""
    ext = np.abs(block.axes.T @ (block.cells * block.cell))
    return f"{nproc} 1 1" if ext[0] >= ext[1] else f"1 {nproc} 1"


def write_snappy_case(closed: Surface, cfg_mesh: dict, case: str, source: str = "[mesh]") -> dict:
    """Write the snappyHexMesh case for the closed boundary into folder ``case``; return what was chosen:
    {"block": Block, "levels": {patch: level}, "location": (3,), "processors": N}."""
    max_size = float(cfg_mesh["max_size"])
    nproc = int(cfg_mesh.get("processors", 1))
    if nproc < 1:
        raise CitySeamError(f"{source} processors = {nproc}: at least 1")
    files = write_stl(closed, os.path.join(case, "constant", "triSurface"), skirt=max_size)
    levels = {}
    for w in files:
        if w == "terrain":
            levels[w] = refinement_level(max_size, float(cfg_mesh["terrain_size"]))
        elif patch_type(w) == "wall":
            levels[w] = refinement_level(max_size, float(cfg_mesh["building_size"]))
        else:
            levels[w] = 0
    lmax = max(levels.values(), default=0)
    block = background_block(closed, max_size, lmax)
    location = location_in_mesh(closed, block, lmax, source)
    region_cell = float(block.cell.max()) / 2 ** max((lv for w, lv in levels.items() if w != "terrain"
                                                      and patch_type(w) == "wall"), default=0)
    _write(case, "system/blockMeshDict", block_mesh_dict(block, is_rectangular(closed)))
    feats = "".join(f"{f}\n{{\n    extractionMethod    extractFromSurface;\n"
                    f"    includedAngle       {FEATURE_INCLUDED_ANGLE:g};\n"
                    "    subsetFeatures\n    {\n        nonManifoldEdges yes;\n        openEdges yes;\n    }\n"
                    "    writeObj            no;\n}\n\n" for f in files.values())
    _write(case, "system/surfaceFeatureExtractDict",
           f"// includedAngle {FEATURE_INCLUDED_ANGLE:g}: edges where the faces turn by more than "
           f"{180 - FEATURE_INCLUDED_ANGLE:g} deg, and each patch file's open edges (where two patches meet)\n\n"
           + feats)
    _write(case, "system/snappyHexMeshDict", snappy_dict(files, levels, location, cfg_mesh, region_cell))
    _write(case, "system/decomposeParDict", f"numberOfSubdomains {nproc};\n\nmethod          scotch;\n\n"
           "// used by Allmesh when this OpenFOAM has no scotch: slabs across the block's longest axis\n"
           f"hierarchicalCoeffs\n{{\n    n               ({_slabs(block, nproc)});\n    order           xyz;\n}}\n")
    _write(case, "system/controlDict", "application     snappyHexMesh;\nstartFrom       startTime;\n"
           "startTime       0;\nstopAt          endTime;\nendTime         0;\ndeltaT          1;\n"
           "writeControl    timeStep;\n"
           "writeInterval   1;\nwriteFormat     ascii;\nwritePrecision  12;\nwriteCompression off;\n"
           "timeFormat      general;\nrunTimeModifiable false;\n")
    _write(case, "system/fvSchemes", "ddtSchemes { default steadyState; }\ngradSchemes { default Gauss linear; }\n"
           "divSchemes { default none; }\nlaplacianSchemes { default Gauss linear corrected; }\n"
           "interpolationSchemes { default linear; }\nsnGradSchemes { default corrected; }\n")
    _write(case, "system/fvSolution", "solvers {}\n")
    path = os.path.join(case, "Allmesh")
    with open(path, "w", encoding="utf-8", newline="\n") as fh:
        fh.write(ALLMESH)
    os.chmod(path, 0o755)
    return {"block": block, "levels": levels, "location": location, "processors": nproc, "files": files}


# ----------------------------------------------------------------------------------------------
# running Allmesh

def _tail(path: str, lines: int = 12) -> str:
    try:
        with open(path, encoding="utf-8", errors="replace") as fh:
            text = fh.read()
    except OSError:
        return "(no log)"
    return " | ".join(ln.strip() for ln in text.strip().splitlines()[-lines:] if ln.strip())


def _kill_group(proc: subprocess.Popen) -> None:
    """End the Allmesh process group (bash, mpirun and its ranks): SIGTERM, then SIGKILL after 5 s."""
    if proc.poll() is not None:
        return
    for sig, wait in ((signal.SIGTERM, 5.0), (signal.SIGKILL, 5.0)):
        try:
            os.killpg(proc.pid, sig)
        except ProcessLookupError:
            return
        try:
            proc.wait(timeout=wait)
            return
        except subprocess.TimeoutExpired:
            continue


def run_allmesh(case: str, progress=no_progress, cancel: Optional[CancelToken] = None,
                timeout: Optional[float] = None, source: str = "[mesh]", args: tuple = ()) -> dict:
    """Run ``case/Allmesh`` in its own process group; return the wall seconds per step (and under "notes"
    what Allmesh noted, e.g. a decomposition method replaced).

    Progress follows the steps and, inside snappyHexMesh, its phases (castellating, snapping, layers) from
    log.snappyHexMesh. The logs stay in ``case``. On cancel (Cancelled), timeout, failure (CitySeamError
    naming the step and its log's last lines) or any exception the whole process group is ended.
    """
    from cityseam.export.openfoam_case import foam_bashrc

    rc = foam_bashrc()
    if rc is None:
        raise CitySeamError(f"{source} engine = \"snappy\": OpenFOAM is not installed (no etc/bashrc found; "
                            "Debian package 'openfoam')")
    env = dict(os.environ, CITYSEAM_FOAM_BASHRC=rc)
    out_path = os.path.join(case, "log.Allmesh")
    t0 = time.monotonic()
    with open(out_path, "w", encoding="utf-8") as out:
        proc = subprocess.Popen(["bash", "-c", f"source {rc} >/dev/null 2>&1; ./Allmesh " + " ".join(args)],
                                cwd=case, stdout=out, stderr=subprocess.STDOUT, start_new_session=True, env=env)
        try:
            shown = None
            while proc.poll() is None:
                if cancel is not None and cancel.cancelled:
                    raise Cancelled("cancelled by the user")
                if timeout is not None and time.monotonic() - t0 > timeout:
                    raise CitySeamError(f"{source}: snappyHexMesh meshing timed out after {timeout:g} s "
                                        f"(logs in {case})")
                step, msg, frac = _progress_of(case, out_path)
                if msg != shown:
                    progress(f"volume mesh: {msg}", frac)
                    shown = msg
                time.sleep(0.3)
        finally:
            _kill_group(proc)
    seconds, failed, notes = {}, None, []
    with open(out_path, encoding="utf-8", errors="replace") as fh:
        for ln in fh:
            parts = ln.split()
            if len(parts) == 4 and parts[0] == "done":
                seconds[parts[1]] = float(parts[3])
            elif parts and parts[0] == "note":
                notes.append(ln.strip()[5:])
            elif parts and parts[0] == "failed":
                failed = parts[1]
    if failed or proc.returncode != 0:
        step = failed or "Allmesh"
        log = os.path.join(case, f"log.{step}") if failed else out_path
        raise CitySeamError(f"{source}: snappy engine: {step} failed (exit code {proc.returncode}); "
                            f"{os.path.basename(log)}: {_tail(log)}")
    seconds["notes"] = notes
    return seconds


def _progress_of(case: str, out_path: str) -> tuple[str, str, float]:
    """(step, message, fraction) of a running Allmesh, from its output and the running step's log."""
    try:
        with open(out_path, encoding="utf-8", errors="replace") as fh:
            steps = [ln.split()[1] for ln in fh if ln.startswith("step ")]
    except OSError:
        steps = []
    if not steps:
        return "", "starting snappyHexMesh case", 0.0
    step = steps[-1]
    frac = _STEP_FRACTION.get(step, 0.0)
    if step == "snappyHexMesh":
        try:
            with open(os.path.join(case, "log.snappyHexMesh"), encoding="utf-8", errors="replace") as fh:
                text = fh.read()
        except OSError:
            text = ""
        for marker, phase, f in _PHASES:
            if marker in text:
                return step, f"snappyHexMesh: {phase}", f
    return step, step, frac


# ----------------------------------------------------------------------------------------------
# reading the results

def read_boundary(polymesh: str) -> list[dict]:
    """The patches of polyMesh/boundary: [{"name", "type", "nFaces", "startFace"}] in file order."""
    with open(os.path.join(polymesh, "boundary"), encoding="utf-8", errors="replace") as fh:
        text = fh.read()
    text = re.sub(r"//.*", "", text)
    body = text[text.index("FoamFile"):]
    body = body[body.index("}") + 1:]
    out = []
    for m in re.finditer(r"([A-Za-z][\w.\-]*)\s*\{([^{}]*)\}", body):
        d = dict(re.findall(r"(\w+)\s+([^;]+);", m.group(2)))
        out.append({"name": m.group(1), "type": d.get("type", "patch").strip(), "nFaces": int(d["nFaces"]),
                    "startFace": int(d["startFace"]), "raw": m.group(0)})
    return out


def drop_empty_patches(polymesh: str) -> list[dict]:
    """Rewrite polyMesh/boundary without its patches of no face (blockMesh's ``background`` once snapping
    moved every face onto the STL patches); return the patches kept."""
    patches = read_boundary(polymesh)
    keep = [p for p in patches if p["nFaces"] > 0]
    if len(keep) != len(patches):
        body = f"{len(keep)}\n(\n" + "".join(f"    {p['raw']}\n" for p in keep) + ")\n"
        with open(os.path.join(polymesh, "boundary"), "w", encoding="utf-8", newline="\n") as fh:
            fh.write(_header("polyBoundaryMesh", "boundary", "constant/polyMesh") + body)
    return keep


def parse_checkmesh(text: str) -> dict:
    """checkMesh's figures: cells by type, points, faces, max non-orthogonality (deg), max skewness, total
    volume (m^3), the failed checks (lines starting with ***) and ok (True for "Mesh OK.")."""
    def num(pattern, cast=float):
        m = re.search(pattern, text, re.M)
        return cast(m.group(1).rstrip(".")) if m else None

    types = {}
    for key in ("hexahedra", "prisms", "wedges", "pyramids", "tet wedges", "tetrahedra", "polyhedra"):
        m = re.search(rf"^\s*{key}:\s+(\d+)", text, re.M)
        if m:
            types[key.replace(" ", "_")] = int(m.group(1))
    failed = [ln.strip().lstrip("*").strip() for ln in text.splitlines() if ln.strip().startswith("***")]
    return {
        "ok": "Mesh OK." in text and not failed,
        "cells": num(r"^\s*cells:\s+(\d+)", int) if re.search(r"^\s*cells:", text, re.M) else None,
        "points": num(r"^\s*points:\s+(\d+)", int),
        "faces": num(r"^\s*faces:\s+(\d+)", int),
        "cell_types": types,
        "max_non_orthogonality_deg": num(r"Mesh non-orthogonality Max:\s*([-\d.eE+]+)"),
        "mean_non_orthogonality_deg": num(r"Mesh non-orthogonality Max:\s*[-\d.eE+]+\s+average:\s*([-\d.eE+]+)"),
        "max_skewness": num(r"Max skewness\s*=\s*([-\d.eE+]+)"),
        "min_volume_m3": num(r"Min volume\s*=\s*([-\d.eE+]+)"),
        "volume_m3": num(r"Total volume\s*=\s*([-\d.eE+]+)"),
        "failed_checks": failed,
    }


def parse_layers(text: str, wanted: int) -> dict:
    """Layer coverage per patch from snappyHexMesh's final layer table: {patch: {"faces", "layers" (mean
    number), "coverage" (mean layers / wanted), "thickness_m", "thickness_percent"}}; {} without layers."""
    out = {}
    idx = text.rfind("overall thickness")  # the table after the last layer iteration
    if idx < 0 or wanted <= 0:
        return out
    lines = text[idx:].splitlines()
    start = None
    for i, ln in enumerate(lines):
        if ln.strip().startswith("-----"):
            start = i + 1
            break
    if start is None:
        return out
    for ln in lines[start:]:
        parts = ln.split()
        if len(parts) < 3:
            break
        try:
            faces, layers = int(parts[1]), float(parts[2])
        except ValueError:
            break
        rest = [float(x) for x in parts[3:5] if re.fullmatch(r"[-\d.eE+]+", x)]
        out[parts[0]] = {"faces": faces, "layers": layers, "coverage": layers / wanted,
                         **({"thickness_m": rest[0]} if rest else {}),
                         **({"thickness_percent": rest[1]} if len(rest) > 1 else {})}
    return out


def _read_list(path: str, start: int = 0, count: Optional[int] = None) -> list[str]:
    """The entries of an ASCII OpenFOAM list file (points, faces), from ``start``, ``count`` of them."""
    with open(path, encoding="utf-8", errors="replace") as fh:
        text = fh.read()
    text = re.sub(r"//.*", "", text)
    body = text[text.index("}", text.index("FoamFile")) + 1:]
    m = re.search(r"^\s*(\d+)\s*\(", body, re.M)
    if m is None:
        raise CitySeamError(f"{path}: not an ASCII OpenFOAM list")
    n = int(m.group(1))
    lines = body[m.end():].splitlines()
    entries = [ln for ln in lines if ln.strip() and ln.strip() != ")"][:n]
    return entries[start:start + count if count is not None else None]


@dataclass
class FoamMesh:
    """A polyMesh made by snappyHexMesh (hex-dominant), with named boundary patches.

    case_dir: the meshing case (Allmesh, system/, constant/triSurface, the logs log.<step>); polymesh_dir:
    its constant/polyMesh. patch_names: in boundary order (CitySeam's names); patch_types: name -> "wall" |
    "patch" | "symmetry"; patch_faces: name -> face count. check: :func:`parse_checkmesh`'s figures; layers:
    :func:`parse_layers`; seconds: wall seconds per Allmesh step. The case folder is removed when the object
    is garbage collected unless ``keep`` (the exports copy what they need).
    """

    case_dir: str
    polymesh_dir: str
    patch_names: list[str]
    patch_types: dict
    patch_faces: dict
    check: dict
    layers: dict = field(default_factory=dict)
    seconds: dict = field(default_factory=dict)
    info: dict = field(default_factory=dict)

    def attach_cleanup(self) -> None:
        """Remove case_dir when this object is garbage collected (or at interpreter exit)."""
        self._finalizer = weakref.finalize(self, shutil.rmtree, self.case_dir, True)

    @property
    def points(self) -> np.ndarray:
        """Mesh points (n,3) m."""
        if getattr(self, "_points", None) is None:
            rows = _read_list(os.path.join(self.polymesh_dir, "points"))
            self._points = np.array([r.strip().strip("()").split() for r in rows], float).reshape(-1, 3)
        return self._points

    def _boundary(self):
        if getattr(self, "_bnd", None) is None:
            patches = read_boundary(self.polymesh_dir)
            start = min(p["startFace"] for p in patches)
            total = sum(p["nFaces"] for p in patches)
            rows = _read_list(os.path.join(self.polymesh_dir, "faces"), start, total)
            faces = [np.array(r[r.index("(") + 1:r.rindex(")")].split(), np.int64) for r in rows]
            pid = np.zeros(len(faces), np.int64)
            for p in patches:
                pid[p["startFace"] - start:p["startFace"] - start + p["nFaces"]] = self.patch_names.index(p["name"])
            self._bnd = (faces, pid, patches, start)
        return self._bnd

    @property
    def bfaces(self) -> np.ndarray:
        """The boundary faces fanned into triangles (t,3) int64, outward from the fluid."""
        self._triangulated()
        return self._bf

    @property
    def bpatch(self) -> np.ndarray:
        """The patch (t,) int64 into patch_names of each triangle of :attr:`bfaces`."""
        self._triangulated()
        return self._bp

    def _triangulated(self):
        if getattr(self, "_bf", None) is None:
            faces, pid, _, _ = self._boundary()
            tris, tp = [], []
            for f, p in zip(faces, pid):
                for k in range(1, len(f) - 1):
                    tris.append((f[0], f[k], f[k + 1]))
                    tp.append(p)
            self._bf = np.array(tris, np.int64).reshape(-1, 3)
            self._bp = np.array(tp, np.int64)

    def face_topology(self) -> dict:
        """Per patch (patch_names order) its first boundary face and face count, and the centres (b,3) m of
        the boundary faces (the OpenFOAM case writer's freestream profiles need them)."""
        faces, pid, patches, start = self._boundary()
        pts = self.points
        by = {p["name"]: p for p in patches}
        return {"patch_start": np.array([by[n]["startFace"] - start for n in self.patch_names]),
                "patch_count": np.array([by[n]["nFaces"] for n in self.patch_names]),
                "centres": np.array([pts[f].mean(axis=0) for f in faces]).reshape(-1, 3)}

    def report(self) -> dict:
        c = self.check
        types = c.get("cell_types", {})
        cells = c.get("cells") or sum(types.values())
        return {
            "engine": "snappy",
            "cells": int(cells or 0),
            "cell_types": dict(types),
            "hex_fraction": (types.get("hexahedra", 0) / cells) if cells else None,
            "points": c.get("points"),
            "patches": dict(self.patch_faces),
            "patch_types": dict(self.patch_types),
            "volume_m3": c.get("volume_m3"),
            "quality": {"checkmesh_ok": c.get("ok"), "failed_checks": list(c.get("failed_checks", [])),
                        "max_non_orthogonality_deg": c.get("max_non_orthogonality_deg"),
                        "mean_non_orthogonality_deg": c.get("mean_non_orthogonality_deg"),
                        "max_skewness": c.get("max_skewness")},
            "layers": dict(self.layers),
            "mesher": {**self.info, "seconds": dict(self.seconds)},
        }


def mesh_snappy(closed: Surface, cfg_mesh: dict, domain_volume: float, workdir, progress, cancel, timeout,
                source: str) -> FoamMesh:
    """The "snappy" engine (see the module docstring). ``workdir`` is not used: the case lives in its own
    temporary folder for as long as the returned FoamMesh (the exports copy it)."""
    from cityseam.core.child import temp_prefix

    case = tempfile.mkdtemp(prefix=temp_prefix("child") + "snappy-")
    try:
        progress("volume mesh: writing the snappyHexMesh case", 0.0)
        chosen = write_snappy_case(closed, cfg_mesh, case, source)
        seconds = run_allmesh(case, progress, cancel, timeout, source)
        fm = foam_mesh_of(case, closed.patch_names, int(cfg_mesh.get("boundary_layers", 0)), source)
    except BaseException:
        shutil.rmtree(case, ignore_errors=True)
        raise
    notes = seconds.pop("notes", [])
    fm.seconds = seconds
    fm.attach_cleanup()
    if not fm.check.get("ok"):
        notes.append("checkMesh: " + ("; ".join(fm.check.get("failed_checks", [])) or "not OK") + " (log.checkMesh)")
    vol = fm.check.get("volume_m3")
    if vol:
        notes.append(f"mesh volume {vol:.6g} m^3 = {100 * vol / domain_volume:.2f} % of the domain's")
    fm.info.update({"engine": "snappy", "processors": chosen["processors"], "levels": chosen["levels"],
                    "location_in_mesh": [float(v) for v in chosen["location"]],
                    "background_cells": [int(n) for n in chosen["block"].cells],
                    "background_cell_m": [float(v) for v in chosen["block"].cell],
                    "domain_volume_m3": domain_volume, "wall_seconds": float(sum(seconds.values())),
                    "notes": notes})
    progress("volume mesh: done", 1.0)
    return fm


def foam_mesh_of(case: str, names: list[str], boundary_layers: int = 0, source: str = "[mesh]") -> FoamMesh:
    """The FoamMesh of a finished Allmesh run in ``case`` (empty patches dropped from its boundary)."""
    from cityseam.export.mesh import patch_words

    poly = os.path.join(case, "constant", "polyMesh")
    patches = drop_empty_patches(poly)
    word_of = dict(zip(patch_words(list(names)), names))
    got = [p["name"] for p in patches]
    stray = [n for n in got if n not in word_of]
    if stray:
        raise CitySeamError(f"{source}: snappyHexMesh left faces on patches {stray} that are not CitySeam "
                            f"patches (the background mesh was not fully snapped onto the domain; see "
                            f"{os.path.join(case, 'log.snappyHexMesh')})")
    with open(os.path.join(case, "log.checkMesh"), encoding="utf-8", errors="replace") as fh:
        check = parse_checkmesh(fh.read())
    try:
        with open(os.path.join(case, "log.snappyHexMesh"), encoding="utf-8", errors="replace") as fh:
            layers = parse_layers(fh.read(), boundary_layers)
    except OSError:
        layers = {}
    return FoamMesh(case_dir=case, polymesh_dir=poly, patch_names=got,
                    patch_types={n: patch_type(n) for n in got},
                    patch_faces={p["name"]: p["nFaces"] for p in patches}, check=check, layers=layers)


# ----------------------------------------------------------------------------------------------
# exports

FOAM_FORMATS = ("openfoam", "vtu", "fluent")


def write_formats(fm: FoamMesh, outdir: str, formats: list[str], name: str) -> list[str]:
    """The [mesh] formats of a snappy mesh: "openfoam" (the meshing case with its polyMesh, dictionaries,
    Allmesh and logs in outdir/<name>_openfoam), "vtu" (foamToVTK: outdir/<name>.vtu), "fluent"
    (foamMeshToFluent: outdir/<name>.msh). Other formats raise CitySeamError before anything is written."""
    from cityseam.core.io_util import atomic_dir, atomic_open
    from cityseam.export.openfoam_case import foam_run

    bad = [f for f in formats if f not in FOAM_FORMATS]
    if bad:
        raise CitySeamError(f"[mesh] formats: {', '.join(repr(b) for b in bad)} "
                            f"{'is' if len(bad) == 1 else 'are'} not available for snappy meshes; "
                            f"allowed: {list(FOAM_FORMATS)} (or engine = \"gmsh\" / \"netgen\" for tetrahedra)")
    paths = []
    os.makedirs(outdir, exist_ok=True)
    for fmt in formats:
        if fmt == "openfoam":
            dest = os.path.join(outdir, f"{name}_openfoam")
            with atomic_dir(dest) as tmp:
                _copy_case(fm.case_dir, tmp)
                with atomic_open(os.path.join(tmp, f"{name}.foam"), "w") as fh:
                    fh.write("")
            paths.append(dest)
        elif fmt == "vtu":
            r = foam_run("foamToVTK -constant -noFunctionObjects -no-boundary", fm.case_dir, timeout=3600)
            found = _newest(os.path.join(fm.case_dir, "VTK"), ".vtu")
            if r.returncode != 0 or found is None:
                raise CitySeamError(f"[mesh] formats: foamToVTK failed: {(r.stdout + r.stderr)[-600:]}")
            dest = os.path.join(outdir, f"{name}.vtu")
            shutil.copyfile(found, dest + ".part")
            os.replace(dest + ".part", dest)
            paths.append(dest)
        elif fmt == "fluent":
            r = foam_run("foamMeshToFluent -noFunctionObjects", fm.case_dir, timeout=3600)
            found = _newest(os.path.join(fm.case_dir, "fluentInterface"), ".msh")
            if r.returncode != 0 or found is None:
                raise CitySeamError(f"[mesh] formats: foamMeshToFluent failed: {(r.stdout + r.stderr)[-600:]}")
            dest = os.path.join(outdir, f"{name}.msh")
            shutil.copyfile(found, dest + ".part")
            os.replace(dest + ".part", dest)
            paths.append(dest)
    return paths


def _newest(folder: str, ext: str) -> Optional[str]:
    found = []
    for root, _, files in os.walk(folder):
        found += [os.path.join(root, f) for f in files if f.endswith(ext)]
    return max(found, key=os.path.getmtime) if found else None


def _copy_case(case: str, dest: str) -> None:
    """The meshing case without processor folders and export leftovers, into existing folder ``dest``."""
    for entry in os.listdir(case):
        if entry.startswith("processor") or entry in ("VTK", "fluentInterface"):
            continue
        src = os.path.join(case, entry)
        if os.path.isdir(src):
            shutil.copytree(src, os.path.join(dest, entry))
        else:
            shutil.copy2(src, os.path.join(dest, entry))
