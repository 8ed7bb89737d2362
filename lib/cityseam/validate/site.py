"""An AIJ case as a CitySeam site: footprints from the boxes, the configuration, the inlet from the approach flow.

Scale. The case is built at full scale: every length of the case frame is multiplied by :data:`SCALE`
(1:100, so Case A's 0.08 x 0.08 x 0.16 m building becomes 8 x 8 x 16 m) and the velocities are kept
(m/s, the velocity scale is 1), so predicted U and k compare with the measured ones directly. This is
sound because the flow around sharp-edged buildings is Reynolds-number independent: the tunnel's
Re_H = U_H H / nu is about 5e4 for Case A, above the ~1.1e4 beyond which the normalised mean field
(U / U_H, k / U_H^2, x / H) no longer changes (Snyder 1981, the criterion the AIJ and COST 732
guidelines quote), so a model-scale and a full-scale solution of the same geometry and inflow give the
same ratios. Full scale is chosen because every length default of the pipeline ([project] precision
1 mm, snap_gap, simplify, bridge widths, the Gmsh size fields) is in building metres: at model scale
each would have to be rescaled by hand, and the wall functions would sit at a y+ the atmospheric
roughness wall function is not written for. The roughness length z0 scales with the lengths.

Inlet. CitySeam's case writer imposes the neutral log law (Richards & Hoxey) with u_ref at z_ref and
z0. The measured approach flow of Case A is closer to a power law than to a log law (no single log
law fits both the ground and the roof within 0.1 m/s), so the fit is constrained: z_ref = H and
u_ref = the measured U_H (the speed every ratio is normalised by is then exact), and z0 alone is the
least-squares fit over :data:`FIT_WINDOW` times H, the heights of the measured points (0.01-0.28 m
for Case A). k at the inlet is the measured profile itself, interpolated at every inlet face (held
constant above the highest measured height), and epsilon = Cmu^(1/2) k dU/dz with dU/dz of the log
law, the inflow of the AIJ guidelines (Tominaga et al. 2008): both replace the atmBoundaryLayerInletK
and atmBoundaryLayerInletEpsilon entries of the written case (:func:`set_inlet_turbulence`).
"""
from __future__ import annotations

import json
import math
import os
import re

import numpy as np

from cityseam.core.io_util import atomic_open
from cityseam.core.model import CitySeamError
from cityseam.export.openfoam_case import CMU, KAPPA

from .reader import AijCase

SCALE = 100.0
"""Full-scale metres per model metre (lengths only; velocities are kept)."""
FIT_WINDOW = (1.0 / 16.0, 1.75)
"""The log-law fit's height window as multiples of H: Case A's points lie at z = 0.01-0.28 m, H = 0.16 m."""
CELLS_PER_SIDE = 12
"""Default cells along the shortest building side (the brief's 10-20; the mesh size of the scores)."""
ITERATIONS = 400
GRADING = 0.05
"""Default simpleFoam iterations."""
CRS = "EPSG:32654"
"""A projected CRS for the footprints (UTM 54N, Tokyo): the pipeline needs one; the case frame is put at
:data:`FALSE_ORIGIN` in it and the run's local frame is read back from its report."""
FALSE_ORIGIN = (500000.0, 3950000.0)


def wind_from_deg(flow_dir) -> float:
    """CitySeam's [domain] wind_from (degrees clockwise from north, where the wind comes FROM; x east, y north)
    for a flow vector (2,) of the case frame (where the wind blows TOWARD; the case frame's x, y are taken as
    east, north). WD = 0 of cases A-D, flow (1, 0) toward +x = east, is the wind from the west: 270."""
    fx, fy = float(flow_dir[0]), float(flow_dir[1])
    if math.hypot(fx, fy) < 1e-9:
        raise CitySeamError(f"flow direction {flow_dir}: a zero vector")
    return round(math.degrees(math.atan2(-fx, -fy)) % 360.0, 9) % 360.0


def fit_log_law(z: np.ndarray, U: np.ndarray, z_ref: float, u_ref: float, window: tuple) -> dict:
    """The roughness length z0 of the log law U(z) = u* / kappa ln((z + z0) / z0) through (z_ref, u_ref) that fits
    the measured (z, U) (m, m/s) best in the least-squares sense over window = (z_lo, z_hi) m.

    Returns {"z0", "u_star", "z_ref", "u_ref", "window", "points", "rms", "max_abs"} (m, m/s; rms and max_abs
    are the fit's residuals over the window).
    """
    z, U = np.asarray(z, float), np.asarray(U, float)
    m = (z >= window[0] * (1 - 1e-9)) & (z <= window[1] * (1 + 1e-9))
    if m.sum() < 2:
        raise CitySeamError(f"log-law fit: fewer than 2 approach-flow heights in the window {window} m")

    def residual(z0: float) -> np.ndarray:
        return u_ref * np.log((z[m] + z0) / z0) / math.log((z_ref + z0) / z0) - U[m]

    grid = np.exp(np.linspace(math.log(1e-7 * z_ref), math.log(0.2 * z_ref), 400))
    cost = np.array([np.sum(residual(g) ** 2) for g in grid])
    i = int(np.argmin(cost))
    lo, hi = grid[max(i - 1, 0)], grid[min(i + 1, len(grid) - 1)]
    for _ in range(60):  # golden section in ln z0 around the best grid point
        a, b = math.log(lo), math.log(hi)
        c, d = b - 0.618 * (b - a), a + 0.618 * (b - a)
        if np.sum(residual(math.exp(c)) ** 2) < np.sum(residual(math.exp(d)) ** 2):
            hi = math.exp(d)
        else:
            lo = math.exp(c)
    z0 = math.sqrt(lo * hi)
    r = residual(z0)
    return {"z0": z0, "u_star": KAPPA * u_ref / math.log((z_ref + z0) / z0), "z_ref": z_ref, "u_ref": u_ref,
            "window": [float(window[0]), float(window[1])], "points": int(m.sum()),
            "rms": float(np.sqrt(np.mean(r ** 2))), "max_abs": float(np.max(np.abs(r)))}


def write_footprints(case: AijCase, config: str, path: str, scale: float = SCALE) -> None:
    """The configuration's boxes as a GeoJSON of rectangles (full-scale m at :data:`FALSE_ORIGIN` in :data:`CRS`)
    with properties ``height`` (top above the ground) and ``base`` (bottom above the ground), m."""
    feats = []
    for i, b in enumerate(case.boxes[config]):
        (x0, y0, z0), (x1, y1, z1) = b.lo * scale, b.hi * scale
        ox, oy = FALSE_ORIGIN
        ring = [[ox + x0, oy + y0], [ox + x1, oy + y0], [ox + x1, oy + y1], [ox + x0, oy + y1], [ox + x0, oy + y0]]
        feats.append({"type": "Feature", "properties": {"id": i + 1, "height": float(z1), "base": float(z0)},
                      "geometry": {"type": "Polygon", "coordinates": [ring]}})
    doc = {"type": "FeatureCollection", "name": f"aij_{case.case_id}_{config}",
           "crs": {"type": "name", "properties": {"name": f"urn:ogc:def:crs:{CRS.replace(':', '::')}"}},
           "features": feats}
    with atomic_open(path, "w") as fh:
        json.dump(doc, fh, indent=1)


def site_config(case: AijCase, config: str, footprints: str, fit: dict, wind_from: float, scale: float = SCALE,
                cells_per_side: int = CELLS_PER_SIDE, engine: str = "gmsh", iterations: int = ITERATIONS) -> dict:
    """The raw configuration (for cityseam.config.from_dict) of the case's site at full scale.

    Mesh sizes follow the smallest building side b: building_size = b / cells_per_side on the buildings,
    twice that on the ground, and cells up to H far away; the domain is the AIJ guideline's (5H inlet,
    lateral and top, 10H outlet) aligned with the wind.
    """
    b = min(float(min(bx.hi[0] - bx.lo[0], bx.hi[1] - bx.lo[1])) for bx in case.boxes[config]) * scale
    H = case.height(config) * scale
    size = b / int(cells_per_side)
    return {
        "project": {"name": f"aij_{case.case_id}", "precision": 0.001},
        "footprints": {"path": footprints, "height_field": "height", "base_field": "base", "simplify": 0.0,
                       "snap_gap": 0.0, "fill_wedge_angle": 0.0},
        "terrain": {"near_edge": size, "max_edge": H, "margin": 0.0, "grading": GRADING},
        "domain": {"guideline": "aij", "wind_from": float(wind_from), "shape": "rectangle"},
        "mesh": {"engine": engine, "building_size": size, "terrain_size": 2 * size, "max_size": H,
                 "formats": ["openfoam"]},
        "case": {"u_ref": float(fit["u_ref"]), "z_ref": float(fit["z_ref"]) * scale, "z0": float(fit["z0"]) * scale,
                 "iterations": int(iterations), "processors": 1},
        "output": {"formats": [], "surface_formats": ["stl"]},
    }


def _inlet_face_centres(polymesh: str, patch: str = "inlet") -> np.ndarray:
    """(f,3) the centres (vertex means) of the faces of ``patch`` in the order of the 0/ field lists."""
    from cityseam.study.comfort import read_faces, read_points

    text = open(os.path.join(polymesh, "boundary")).read()
    m = re.search(rf"^\s*{patch}\s*\{{([^}}]*)\}}", text, re.M)
    if not m:
        raise CitySeamError(f"{polymesh}/boundary: no {patch!r} patch")
    n = int(re.search(r"nFaces\s+(\d+)", m.group(1)).group(1))
    s = int(re.search(r"startFace\s+(\d+)", m.group(1)).group(1))
    pts = read_points(os.path.join(polymesh, "points"))
    faces = read_faces(os.path.join(polymesh, "faces"))[s:s + n]
    return np.array([pts[np.asarray(f)].mean(axis=0) for f in faces])


def _replace_patch(path: str, patch: str, body: str) -> None:
    text = open(path).read()
    new, count = re.subn(rf"(^\s*{patch}\s*\{{)[^}}]*(\}})", lambda m: m.group(1) + "\n" + body + "    " + m.group(2),
                         text, count=1, flags=re.M)
    if count != 1:
        raise CitySeamError(f"{path}: no {patch!r} entry to set the inlet profile in")
    with atomic_open(path, "w") as fh:
        fh.write(new)


def _list(values: np.ndarray) -> str:
    return f"nonuniform List<scalar>\n{len(values)}\n(\n" + "\n".join(f"{v:.6g}" for v in values) + "\n)"


def set_inlet_turbulence(case_dir: str, case: AijCase, fit: dict, scale: float = SCALE, z_ground: float = 0.0) -> dict:
    """Replace the inlet k and epsilon of the written case by the measured k profile (see the module doc).

    Returns {"faces", "k_min", "k_max"} (m^2/s^2) for the report.
    """
    c = _inlet_face_centres(os.path.join(case_dir, "constant", "polyMesh"))
    z_full = np.maximum(c[:, 2] - z_ground, 0.0)
    k = case.approach.k_at(z_full / scale)
    z0 = fit["z0"] * scale
    dudz = fit["u_star"] / (KAPPA * (z_full + z0))
    eps = math.sqrt(CMU) * k * dudz
    _replace_patch(os.path.join(case_dir, "0", "k"), "inlet",
                   f"        type            fixedValue;\n        value           {_list(k)};\n")
    _replace_patch(os.path.join(case_dir, "0", "epsilon"), "inlet",
                   f"        type            fixedValue;\n        value           {_list(eps)};\n")
    return {"faces": int(len(c)), "k_min": float(k.min()), "k_max": float(k.max())}
