"""The closed domain boundary as STL: multi-solid ASCII (one solid per patch, named with valid
OpenFOAM words, for snappyHexMesh / surfaceFeatureExtract) and binary (attribute = patch id)."""
from __future__ import annotations

import os

import numpy as np

from cityseam.core.io_util import atomic_open

from . import patch_words, rows_text


def _normals(p, f):
    n = np.cross(p[f[:, 1]] - p[f[:, 0]], p[f[:, 2]] - p[f[:, 0]])
    return n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)


def write_stl(vm, outdir: str, frame, name: str) -> list[str]:
    p = np.asarray(vm.points, float)
    f = np.asarray(vm.bfaces, np.int64)
    words = patch_words(vm.patch_names)
    ascii_path = os.path.join(outdir, f"{name}_boundary.stl")
    with atomic_open(ascii_path, "w") as fh:
        for i, w in enumerate(words):
            sel = f[vm.bpatch == i]
            if not len(sel):
                continue
            n = _normals(p, sel)
            rows = np.column_stack([n, p[sel[:, 0]], p[sel[:, 1]], p[sel[:, 2]]])
            text = rows_text(rows, ("facet normal %.7e %.7e %.7e\n  outer loop\n    vertex %.10e %.10e %.10e\n"
                                    "    vertex %.10e %.10e %.10e\n    vertex %.10e %.10e %.10e\n"
                                    "  endloop\nendfacet"))
            fh.write(f"solid {w}\n{text}endsolid {w}\n")
    bin_path = os.path.join(outdir, f"{name}_boundary_binary.stl")
    rec = np.zeros(len(f), dtype=[("n", "<f4", 3), ("v", "<f4", (3, 3)), ("attr", "<u2")])
    rec["n"] = _normals(p, f)
    rec["v"] = p[f]
    rec["attr"] = np.asarray(vm.bpatch, np.uint16)
    with atomic_open(bin_path, "wb") as fh:
        head = f"CitySeam {name} closed domain boundary, local frame (m)".encode()[:80]
        fh.write(head.ljust(80, b" "))
        fh.write(np.uint32(len(f)).tobytes())
        fh.write(rec.tobytes())
    return [ascii_path, bin_path]
