"""OpenFOAM polyMesh writer (points, faces, owner, neighbour, boundary) with the real patch names and types.

Faces: internal faces first in upper-triangular order (sorted by owner, then neighbour; each
oriented from owner to neighbour), then the boundary faces patch by patch, oriented out of the
domain. Coordinates are the local frame (m); the frame is written beside the mesh.
"""
from __future__ import annotations

import os

import numpy as np

from cityseam.core.geometry import TET_FACES
from cityseam.core.io_util import atomic_dir, atomic_open
from cityseam.core.model import CitySeamError

from . import format_rows, patch_words


def _key(tri_sorted: np.ndarray, n: int) -> np.ndarray:
    if n >= 1 << 21:
        raise CitySeamError(f"OpenFOAM export: {n} points is more than this writer supports (2,097,151)")
    t = tri_sorted.astype(np.int64)
    return (t[:, 0] << 42) | (t[:, 1] << 21) | t[:, 2]


def face_topology(vm) -> dict:
    """The finite-volume face arrays of a tet mesh.

    Returns faces (f,3) int64, owner (f,), neighbour (ni,), and per patch (in vm.patch_names
    order) its start face and count; faces [0, ni) are internal, oriented owner -> neighbour,
    the rest boundary faces oriented out of the domain.
    """
    cached = getattr(vm, "_face_topology", None)  # the polyMesh and the OpenFOAM case both need it
    if cached is not None and cached[0] is vm.tets and cached[1] is vm.bfaces and cached[2] is vm.bpatch:
        return cached[3]
    topo = _face_topology(vm)
    try:
        vm._face_topology = (vm.tets, vm.bfaces, vm.bpatch, topo)
    except AttributeError:  # a slotted or frozen mesh object: no cache
        pass
    return topo


def _face_topology(vm) -> dict:
    tets = np.asarray(vm.tets, np.int64)
    n = len(vm.points)
    F = tets[:, TET_FACES].reshape(-1, 3)
    cell = np.repeat(np.arange(len(tets), dtype=np.int64), 4)
    key = _key(np.sort(F, axis=1), n)
    order = np.argsort(key, kind="stable")
    ks = key[order]
    same = ks[1:] == ks[:-1]
    if np.any(same[1:] & same[:-1]):
        raise CitySeamError("OpenFOAM export: a face is shared by more than two tetrahedra (invalid mesh)")
    first = np.where(same)[0]
    a, b = order[first], order[first + 1]
    paired = np.zeros(len(F), bool)
    paired[a] = paired[b] = True
    ca, cb = cell[a], cell[b]
    own = np.minimum(ca, cb)
    nei = np.maximum(ca, cb)
    src = np.where(ca < cb, a, b)  # take the owner's outward orientation
    io_ = np.lexsort((nei, own))
    int_faces, int_own, int_nei = F[src[io_]], own[io_], nei[io_]
    bidx = np.where(~paired)[0]
    bkey = key[bidx]
    vkey = _key(np.sort(np.asarray(vm.bfaces, np.int64), axis=1), n)
    vo = np.argsort(vkey)
    pos = np.searchsorted(vkey[vo], bkey)
    pos = np.clip(pos, 0, len(vo) - 1)
    found = vkey[vo][pos] == bkey
    if not np.all(found) or len(bidx) != len(vkey):
        raise CitySeamError(f"OpenFOAM export: {int((~found).sum())} boundary faces of the tetrahedra carry no patch "
                            f"({len(bidx)} open tet faces, {len(vkey)} boundary triangles)")
    bpatch = np.asarray(vm.bpatch, np.int64)[vo][pos]
    bo = np.lexsort((cell[bidx], bpatch))
    bfaces, bown, bp = F[bidx[bo]], cell[bidx[bo]], bpatch[bo]
    counts = np.bincount(bp, minlength=len(vm.patch_names))
    starts = len(int_faces) + np.concatenate([[0], np.cumsum(counts)[:-1]])
    return {"faces": np.vstack([int_faces, bfaces]), "owner": np.concatenate([int_own, bown]),
            "neighbour": int_nei, "patch_start": starts.astype(np.int64), "patch_count": counts.astype(np.int64)}


def _header(cls: str, obj: str, note: str = "") -> str:
    note_line = f'    note        "{note}";\n' if note else ""
    return ("FoamFile\n{\n    version     2.0;\n    format      ascii;\n"
            f"    class       {cls};\n{note_line}    location    \"constant/polyMesh\";\n"
            f"    object      {obj};\n}}\n\n")


def _write_list(path: str, cls: str, obj: str, rows: np.ndarray, fmt: str, note: str = "") -> None:
    with atomic_open(path, "w") as fh:
        fh.write(_header(cls, obj, note))
        fh.write(f"{len(rows)}\n(\n")
        for text in format_rows(rows, fmt):
            fh.write(text)
        fh.write(")\n")


FOAM_TYPES = {"wall": "wall", "patch": "patch", "symmetry": "symmetry"}


def write_polymesh(vm, polymesh_dir: str) -> list[str]:
    """Write constant/polyMesh files into ``polymesh_dir`` (replaced as a whole); return the paths."""
    topo = face_topology(vm)
    words = patch_words(vm.patch_names)
    nc = len(vm.tets)
    note = (f"nPoints:{len(vm.points)}  nCells:{nc}  nFaces:{len(topo['faces'])}  "
            f"nInternalFaces:{len(topo['neighbour'])}")
    with atomic_dir(polymesh_dir) as tmp:
        _write_list(os.path.join(tmp, "points"), "vectorField", "points", np.asarray(vm.points, float),
                    "(%.10g %.10g %.10g)")
        _write_list(os.path.join(tmp, "faces"), "faceList", "faces", topo["faces"], "3(%d %d %d)")
        _write_list(os.path.join(tmp, "owner"), "labelList", "owner", topo["owner"][:, None], "%d", note)
        _write_list(os.path.join(tmp, "neighbour"), "labelList", "neighbour", topo["neighbour"][:, None], "%d", note)
        entries = []
        for i, w in enumerate(words):
            if topo["patch_count"][i] == 0:
                continue
            t = FOAM_TYPES.get(vm.patch_types.get(vm.patch_names[i], "patch"), "patch")
            group = f"        inGroups        1({t});\n" if t in ("wall", "symmetry") else ""
            entries.append(f"    {w}\n    {{\n        type            {t};\n{group}"
                           f"        nFaces          {topo['patch_count'][i]};\n"
                           f"        startFace       {topo['patch_start'][i]};\n    }}\n")
        with atomic_open(os.path.join(tmp, "boundary"), "w") as fh:
            fh.write(_header("polyBoundaryMesh", "boundary"))
            fh.write(f"{len(entries)}\n(\n" + "".join(entries) + ")\n")
    return [os.path.join(polymesh_dir, f) for f in ("points", "faces", "owner", "neighbour", "boundary")]


MIN_CONTROL = """FoamFile
{
    version     2.0;
    format      ascii;
    class       dictionary;
    object      %s;
}

%s
"""


def write_minimal_system(case_dir: str) -> list[str]:
    """A system/ folder just complete enough for checkMesh and paraFoam to open the mesh."""
    files = {
        "controlDict": "application simpleFoam;\nstartFrom startTime;\nstartTime 0;\nstopAt endTime;\nendTime 1;\n"
                       "deltaT 1;\nwriteControl timeStep;\nwriteInterval 1;\nwriteFormat ascii;\n",
        "fvSchemes": "ddtSchemes { default steadyState; }\ngradSchemes { default Gauss linear; }\n"
                     "divSchemes { default none; }\nlaplacianSchemes { default Gauss linear corrected; }\n"
                     "interpolationSchemes { default linear; }\nsnGradSchemes { default corrected; }\n",
        "fvSolution": "solvers {}\nSIMPLE {}\n",
    }
    out = []
    for fname, body in files.items():
        p = os.path.join(case_dir, "system", fname)
        with atomic_open(p, "w") as fh:
            fh.write(MIN_CONTROL % (fname, body))
        out.append(p)
    return out


def write_openfoam(vm, outdir: str, frame, name: str) -> list[str]:
    """``outdir/<name>_openfoam/``: constant/polyMesh plus a minimal system/ (checkMesh runs there).

    With [mesh] cells = "poly" (``vm.poly``, :mod:`cityseam.export.polydual`) the polyhedral dual instead."""
    if getattr(vm, "poly", None) is not None:
        from cityseam.export.polydual import write_openfoam_poly

        return write_openfoam_poly(vm.poly, outdir, name)
    case = os.path.join(outdir, f"{name}_openfoam")
    paths = write_polymesh(vm, os.path.join(case, "constant", "polyMesh"))
    paths += write_minimal_system(case)
    with atomic_open(os.path.join(case, f"{name}.foam"), "w") as fh:
        fh.write("")
    return paths
