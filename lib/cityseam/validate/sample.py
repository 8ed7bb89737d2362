"""The solved case's U and k at the measured points.

The last time folder's U and k (ascii, as the case writes them) are interpolated at each point as the
inverse-distance (1/d^2) mean of the :data:`NEIGHBOURS` nearest cell centres (exact for a point on a
centre). A point inside or on a building box is not sampled (reason "inside the building"), nor one
outside the mesh's bounding box ("outside the domain").
"""
from __future__ import annotations

import os
import re

import numpy as np

from cityseam.core.model import CitySeamError

NEIGHBOURS = 8
INSIDE = "inside the building"
OUTSIDE = "outside the domain"


def read_internal_scalar(path: str, n_cells: int) -> np.ndarray:
    """(c,) the internalField of a volScalarField file (ascii, uniform or nonuniform)."""
    from cityseam.study.comfort import _foam_list

    try:
        text = open(path).read()
    except OSError as exc:
        raise CitySeamError(f"{path}: cannot read the field: {exc.strerror or exc}") from None
    m = re.search(r"internalField\s+(.*?)\bboundaryField", text, re.S)
    if not m:
        raise CitySeamError(f"{path}: no internalField")
    body = m.group(1).strip()
    if body.startswith("uniform"):
        return np.full(n_cells, float(body.split()[1].rstrip(";")))
    vals = np.array(_foam_list(body.split(">", 1)[1], path).split(), float)
    if len(vals) != n_cells:
        raise CitySeamError(f"{path}: {len(vals)} values for {n_cells} cells (mesh and fields do not match)")
    return vals


def exclusions(xyz_case: np.ndarray, boxes: list, bounds_case: tuple) -> list:
    """Per point (n,3; case frame, m) the reason it cannot be sampled, or "" (boxes: reader.Box; bounds_case:
    (lo (3,), hi (3,)) of the mesh in the case frame)."""
    reasons = []
    lo, hi = np.asarray(bounds_case[0], float), np.asarray(bounds_case[1], float)
    inside = np.zeros(len(xyz_case), bool)
    for b in boxes:
        inside |= b.contains(xyz_case, tol=1e-9)
    for p, ins in zip(np.asarray(xyz_case, float), inside):
        reasons.append(INSIDE if ins else OUTSIDE if np.any(p < lo) or np.any(p > hi) else "")
    return reasons


def sample_case(case_dir: str, xyz: np.ndarray, neighbours: int = NEIGHBOURS) -> dict:
    """{"time", "U" (n,3) m/s, "k" (n,) m^2/s^2, "nearest" (n,) m to the nearest cell centre, "cells"} at the
    points xyz (n,3) of the case's local frame, from its last time folder."""
    from scipy.spatial import cKDTree

    from cityseam.study.comfort import cell_centres, last_time, read_internal_vector

    t = last_time(case_dir)
    if t is None:
        raise CitySeamError(f"{case_dir}: no solution (no time folder with U)")
    centres = cell_centres(os.path.join(case_dir, "constant", "polyMesh"))
    U = read_internal_vector(os.path.join(t, "U"), len(centres))
    k = read_internal_scalar(os.path.join(t, "k"), len(centres))
    xyz = np.asarray(xyz, float).reshape(-1, 3)
    if not len(xyz):
        return {"time": os.path.basename(t), "U": np.zeros((0, 3)), "k": np.zeros(0), "nearest": np.zeros(0),
                "cells": len(centres)}
    d, idx = cKDTree(centres).query(xyz, k=min(neighbours, len(centres)))
    d, idx = d.reshape(len(xyz), -1), idx.reshape(len(xyz), -1)
    w = 1.0 / np.maximum(d, 1e-9) ** 2
    w /= w.sum(axis=1, keepdims=True)
    return {"time": os.path.basename(t), "U": np.einsum("nk,nkj->nj", w, U[idx]), "k": (w * k[idx]).sum(axis=1),
            "nearest": d[:, 0], "cells": len(centres)}


def mesh_bounds(case_dir: str) -> tuple[np.ndarray, np.ndarray]:
    """(lo (3,), hi (3,)) of the case's mesh points (local frame, m)."""
    from cityseam.study.comfort import read_points

    pts = read_points(os.path.join(case_dir, "constant", "polyMesh", "points"))
    return pts.min(axis=0), pts.max(axis=0)
