"""A case folder of the cleaned AIJ UWE format: geometry boxes, measured points, approach flow.

The format (the release's SCHEMA.md): a data folder holds ``approach_flow.csv`` (rows ``case_id, z, U,
uu, vv, ww, k``; or ``cases/<id>/approach_flow.csv``), optionally ``directions.csv`` (the flow vector
per case, configuration, instrument and wind direction), and ``cases/<id>/`` with ``geometry.json``
(per configuration the axis-aligned boxes, metres, the points' frame) and ``points.csv`` (one row per
configuration, instrument, point and wind direction: x y z in m; U V W in m/s; uu vv ww k in m^2/s^2;
Vs in m/s; an empty cell = not measured = NaN). Lengths are in the case frame: right-handed, +z up,
origin on the ground; model-scale metres for cases A-D.

Wind direction: the column ``wind_direction_deg`` is the AIJ turntable angle WD for A-D, 0 = flow along
+x. Its rotation sense differs between cases (C turns toward -y, D toward +y), so a non-zero WD is
turned into a flow vector only through ``directions.csv``; WD = 0 is (1, 0) by the schema's definition.
"""
from __future__ import annotations

import csv
import json
import math
import os
from dataclasses import dataclass, field

import numpy as np

from cityseam.core.model import CitySeamError

QUANTITIES = ("U", "V", "W", "uu", "vv", "ww", "k", "Vs")
"""The measured columns read from points.csv (units: SCHEMA.md section 1)."""


@dataclass
class Box:
    """An axis-aligned building box of the case frame: lo, hi (3,) in m."""

    lo: np.ndarray
    hi: np.ndarray

    def contains(self, xyz: np.ndarray, tol: float = 0.0) -> np.ndarray:
        """(n,) True for the points (n,3) inside the box or on its faces (within tol, m)."""
        xyz = np.atleast_2d(np.asarray(xyz, float))
        return np.all((xyz >= self.lo - tol) & (xyz <= self.hi + tol), axis=1)


@dataclass
class PointSet:
    """The measured points of one (configuration, instrument, wind direction).

    point_id (n,) int; xyz (n,3) m in the case frame; values {column: (n,) float, NaN = not measured};
    flow_dir (2,) the unit vector the mean wind blows toward in the case frame.
    """

    config: str
    instrument: str
    wind_direction_deg: float
    point_id: np.ndarray
    xyz: np.ndarray
    values: dict
    flow_dir: tuple = (1.0, 0.0)

    @property
    def key(self) -> str:
        return f"{self.config}/{self.instrument}/WD{self.wind_direction_deg:g}"


@dataclass
class ApproachFlow:
    """The measured approach-flow profile of a case: z (n,) m ascending, U (n,) m/s, k (n,) m^2/s^2 (NaN if absent)."""

    z: np.ndarray
    U: np.ndarray
    k: np.ndarray

    def speed_at(self, z: float) -> float:
        """U (m/s) at height z (m), linear in ln z between the measured heights (clamped at the ends)."""
        return float(np.interp(math.log(z), np.log(self.z), self.U))

    def k_at(self, z: np.ndarray) -> np.ndarray:
        """k (m^2/s^2) at the heights z (m), linear in z between the measured heights (held beyond them)."""
        ok = np.isfinite(self.k)
        if not ok.any():
            raise CitySeamError("approach flow: no k measured, so the inlet k cannot come from the profile")
        return np.interp(np.asarray(z, float), self.z[ok], self.k[ok])


@dataclass
class AijCase:
    """A case of the cleaned format (see the module doc); lengths in model metres, the case frame."""

    case_id: str
    folder: str
    boxes: dict  # {config: [Box, ...]}
    point_sets: list = field(default_factory=list)  # [PointSet]
    approach: ApproachFlow = None
    sources: list = field(default_factory=list)  # the files read

    def height(self, config: str) -> float:
        """H (m): the top of the tallest box of the configuration."""
        return max(float(b.hi[2]) for b in self.boxes[config])

    def u_h(self, config: str) -> float:
        """U_H (m/s): the approach-flow speed at the tallest box's top."""
        return self.approach.speed_at(self.height(config))


def _float(text: str, where: str) -> float:
    text = (text or "").strip()
    if not text:
        return math.nan
    try:
        return float(text)
    except ValueError:
        raise CitySeamError(f"{where}: {text!r} is not a number") from None


def _rows(path: str) -> list[dict]:
    try:
        with open(path, newline="", encoding="utf-8") as fh:
            return list(csv.DictReader(fh))
    except FileNotFoundError:
        raise CitySeamError(f"{path}: file not found") from None
    except (OSError, UnicodeDecodeError, csv.Error) as exc:
        raise CitySeamError(f"{path}: cannot read the table: {exc}") from None


def _need(path: str, rows: list[dict], columns) -> None:
    have = set(rows[0]) if rows else set()
    missing = [c for c in columns if c not in have]
    if missing:
        raise CitySeamError(f"{path}: missing column(s) {missing} (the cleaned AIJ format; see its SCHEMA.md)")


def read_geometry(path: str) -> dict:
    """{configuration: [Box]} from a case's geometry.json (the ``boxes`` of each entry of ``files``)."""
    try:
        with open(path, encoding="utf-8") as fh:
            meta = json.load(fh)
    except FileNotFoundError:
        raise CitySeamError(f"{path}: file not found") from None
    except (OSError, ValueError) as exc:
        raise CitySeamError(f"{path}: not a readable JSON file: {exc}") from None
    out: dict = {}
    for i, entry in enumerate(meta.get("files", [])):
        boxes = entry.get("boxes")
        if not boxes:
            continue
        config = str(entry.get("configuration", "default"))
        for j, b in enumerate(boxes):
            try:
                lo, hi = np.array(b["min"], float), np.array(b["max"], float)
            except (KeyError, TypeError, ValueError):
                raise CitySeamError(f"{path}: files[{i}].boxes[{j}]: needs min and max as [x, y, z]") from None
            if lo.shape != (3,) or hi.shape != (3,) or not np.all(hi > lo):
                raise CitySeamError(f"{path}: files[{i}].boxes[{j}]: min {lo.tolist()} must be below max "
                                    f"{hi.tolist()} on every axis")
            out.setdefault(config, []).append(Box(lo, hi))
    if not out:
        raise CitySeamError(f"{path}: no boxes (the cleaned format lists each configuration's boxes under files[])")
    return out


def read_approach_flow(data_dir: str, case_id: str) -> tuple[ApproachFlow, str]:
    """The case's approach-flow profile and the file it came from (cases/<id>/approach_flow.csv, else the
    data folder's approach_flow.csv filtered by case_id)."""
    own = os.path.join(data_dir, "cases", case_id, "approach_flow.csv")
    path = own if os.path.exists(own) else os.path.join(data_dir, "approach_flow.csv")
    rows = _rows(path)
    _need(path, rows, ("z", "U"))
    if "case_id" in (rows[0] if rows else {}):
        rows = [r for r in rows if r["case_id"] == case_id]
    if len(rows) < 2:
        raise CitySeamError(f"{path}: fewer than 2 approach-flow rows for case {case_id}")
    z = np.array([_float(r["z"], f"{path}: z") for r in rows])
    U = np.array([_float(r["U"], f"{path}: U") for r in rows])
    k = np.array([_float(r.get("k", ""), f"{path}: k") for r in rows])
    order = np.argsort(z)
    z, U, k = z[order], U[order], k[order]
    if not (np.all(np.isfinite(z)) and np.all(z > 0) and np.all(np.diff(z) > 0)):
        raise CitySeamError(f"{path}: case {case_id}: the heights z must be positive and distinct")
    if not np.all(np.isfinite(U)):
        raise CitySeamError(f"{path}: case {case_id}: U is missing at some height")
    return ApproachFlow(z, U, k), path


def read_directions(data_dir: str, case_id: str) -> dict:
    """{(config, instrument, WD): (fx, fy)} from directions.csv (the case's own, else the data folder's); {} if none."""
    for path in (os.path.join(data_dir, "cases", case_id, "directions.csv"), os.path.join(data_dir, "directions.csv")):
        if os.path.exists(path):
            rows = [r for r in _rows(path) if r.get("case_id", case_id) == case_id]
            if rows:
                _need(path, rows, ("config", "instrument", "wind_direction_deg", "flow_dir_x", "flow_dir_y"))
            return {(r["config"], r["instrument"], _float(r["wind_direction_deg"], path)):
                    (_float(r["flow_dir_x"], path), _float(r["flow_dir_y"], path)) for r in rows}
    return {}


def read_case(data_dir: str, case_id: str) -> AijCase:
    """Read case ``case_id`` of the cleaned-format data folder ``data_dir`` (see the module doc)."""
    folder = os.path.join(data_dir, "cases", case_id)
    if not os.path.isdir(folder):
        have = sorted(os.listdir(os.path.join(data_dir, "cases"))) if os.path.isdir(
            os.path.join(data_dir, "cases")) else []
        raise CitySeamError(f"{folder}: no such case folder (cases here: {have or 'none'})")
    geo = os.path.join(folder, "geometry.json")
    boxes = read_geometry(geo)
    approach, ap_path = read_approach_flow(data_dir, case_id)
    pts_path = os.path.join(folder, "points.csv")
    rows = _rows(pts_path)
    _need(pts_path, rows, ("config", "instrument", "point_id", "wind_direction_deg", "x", "y", "z"))
    directions = read_directions(data_dir, case_id)
    groups: dict = {}
    for n, r in enumerate(rows, start=2):
        if r.get("case_id", case_id) != case_id:
            continue
        key = (r["config"], r["instrument"], _float(r["wind_direction_deg"], f"{pts_path}:{n}"))
        groups.setdefault(key, []).append((n, r))
    sets = []
    for (config, instrument, wd), items in sorted(groups.items()):
        if config not in boxes:
            raise CitySeamError(f"{pts_path}: configuration {config!r} has no boxes in {geo} "
                                f"(it has {sorted(boxes)})")
        if (config, instrument, wd) in directions:
            flow = directions[(config, instrument, wd)]
        elif wd == 0:
            flow = (1.0, 0.0)  # SCHEMA.md: WD = 0 is flow along +x for A-D
        else:
            raise CitySeamError(f"{pts_path}: wind direction {wd:g} deg ({config}, {instrument}) has no flow vector: "
                                "the rotation sense differs per case, so it is read from directions.csv, which is "
                                f"not in {data_dir}")
        xyz = np.array([[_float(r[c], f"{pts_path}:{n}: {c}") for c in "xyz"] for n, r in items])
        if not np.all(np.isfinite(xyz)):
            bad = next(n for (n, _), p in zip(items, xyz) if not np.all(np.isfinite(p)))
            raise CitySeamError(f"{pts_path}:{bad}: a point without coordinates")
        values = {q: np.array([_float(r.get(q, ""), f"{pts_path}:{n}: {q}") for n, r in items]) for q in QUANTITIES}
        pid = np.array([int(_float(r["point_id"], f"{pts_path}:{n}: point_id")) for n, r in items])
        sets.append(PointSet(config, instrument, wd, pid, xyz, values, tuple(float(v) for v in flow)))
    if not sets:
        raise CitySeamError(f"{pts_path}: no measured points of case {case_id}")
    return AijCase(case_id, folder, boxes, sets, approach, [geo, pts_path, ap_path])
