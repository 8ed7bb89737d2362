"""The wind climate of a site and the comfort criteria it is judged by.

Climate CSV (``[study] climate``), one row per direction sector, a header line with these columns
(any order, extra columns ignored; lines starting with ``#`` are comments):

=========  ===============================================================================
direction  sector centre, degrees clockwise from north, where the wind comes from
frequency  fraction of the time the wind blows from this sector (the column sums to 1;
           percentages summing to 100 are accepted too)
c          Weibull scale parameter (m/s) of the wind speed at the study's z_ref (e.g. 10 m)
k          Weibull shape parameter (-)
=========  ===============================================================================

The local speed at a point is U = K x U_zref with K the speed ratio of the simulated direction
nearest to the sector, so P(U > T) = sum_i f_i exp(-(T / (K_i c_i))^k_i) (the Weibull
exceedance of each sector, weighted by its frequency). The climate is taken as measured over the
study's upstream roughness z0 (no correction between airport and site terrain is made).

Criteria (:data:`LAWSON_LDDC`): a cell gets the first comfort class whose threshold speed is
exceeded less often than its limit, else the last class ("uncomfortable"); the safety criterion
flags cells where its threshold is exceeded more often than its limit. Pass another table of the
same form to :func:`comfort_classes` to use other criteria (e.g. NEN 8100 or the Lawson 2001 set).
"""
from __future__ import annotations

import csv
from dataclasses import dataclass

import numpy as np

from cityseam.core.model import CitySeamError


@dataclass(frozen=True)
class Criterion:
    """A comfort class: acceptable while ``threshold`` (m/s) is exceeded less than ``limit`` (fraction) of the time."""

    code: int  # the value in comfort.tif
    name: str
    threshold: float  # m/s; inf for the catch-all last class
    limit: float  # exceedance fraction
    color: str  # "#rrggbb" for the map and the GeoTIFF colour table


# Lawson LDDC (London Docklands, as used by the City of London): exceedance < 5 % of the time
LAWSON_LDDC = {
    "classes": (
        Criterion(1, "sitting", 4.0, 0.05, "#1a9641"),
        Criterion(2, "standing", 6.0, 0.05, "#a6d96a"),
        Criterion(3, "strolling", 8.0, 0.05, "#ffffbf"),
        Criterion(4, "business walking", 10.0, 0.05, "#fdae61"),
        Criterion(5, "uncomfortable", float("inf"), 1.0, "#d7191c"),
    ),
    # unsafe for the general public: 15 m/s exceeded more than 0.022 % of the time (about 2 h a year)
    "safety": Criterion(9, "unsafe", 15.0, 0.00022, "#7b3294"),
}


@dataclass
class Climate:
    """Sectors of a wind climate: direction (deg), frequency (fraction), Weibull c (m/s) and k, each (s,)."""

    direction: np.ndarray
    frequency: np.ndarray
    c: np.ndarray
    k: np.ndarray
    source: str = "<climate>"


def read_climate(path: str) -> Climate:
    """Read a climate CSV (see the module doc); CitySeamError naming the file, row and column on bad input."""
    try:
        with open(path, newline="") as fh:
            rows = [r for r in fh if r.strip() and not r.lstrip().startswith("#")]
    except OSError as exc:
        raise CitySeamError(f"{path}: cannot read the climate file ({exc})") from None
    reader = csv.DictReader(rows)
    cols = {c.strip().lower(): c for c in (reader.fieldnames or [])}
    missing = [c for c in ("direction", "frequency", "c", "k") if c not in cols]
    if missing:
        raise CitySeamError(f"{path}: the climate file lacks the column(s) {missing} "
                            f"(needs direction, frequency, c, k; has {list(cols)})")
    vals = {c: [] for c in ("direction", "frequency", "c", "k")}
    for i, row in enumerate(reader, start=2):
        for c in vals:
            try:
                v = float(row[cols[c]])
            except (TypeError, ValueError):
                raise CitySeamError(f"{path}: row {i}: {c} = {row.get(cols[c])!r} is not a number") from None
            if not np.isfinite(v) or (c in ("c", "k") and v <= 0) or (c == "frequency" and v < 0):
                raise CitySeamError(f"{path}: row {i}: {c} = {v} is out of range "
                                    f"({'must be > 0' if c in ('c', 'k') else 'must be >= 0'})")
            vals[c].append(v)
    if not vals["direction"]:
        raise CitySeamError(f"{path}: the climate file has no sector rows")
    f = np.array(vals["frequency"])
    total = f.sum()
    if abs(total - 100.0) < 1.0:
        f = f / 100.0
    elif abs(total - 1.0) > 0.01:
        raise CitySeamError(f"{path}: the frequencies sum to {total:g}; they must sum to 1 (or 100 %)")
    return Climate(np.array(vals["direction"]) % 360.0, f / f.sum(), np.array(vals["c"]), np.array(vals["k"]), path)


def sector_directions(climate: Climate, directions: list[float]) -> np.ndarray:
    """(s,) the index into ``directions`` of the simulated direction nearest to each climate sector.

    CitySeamError when a sector is farther from every simulated direction than half their spacing.
    """
    d = np.asarray(directions, float)
    diff = np.abs((climate.direction[:, None] - d[None, :] + 180.0) % 360.0 - 180.0)
    idx = np.argmin(diff, axis=1)
    allowed = 180.0 / len(d) + 1e-6
    far = np.where(diff[np.arange(len(idx)), idx] > allowed)[0]
    if len(far):
        s = far[0]
        raise CitySeamError(f"{climate.source}: the sector at {climate.direction[s]:g} deg is "
                            f"{diff[s, idx[s]]:g} deg from the nearest simulated direction; the study's "
                            f"directions {list(d)} must cover the climate's sectors")
    return idx


def exceedance(K: np.ndarray, climate: Climate, sector_dir: np.ndarray, threshold: float) -> np.ndarray:
    """P(U > threshold) per cell: sum over sectors f_i exp(-(threshold / (K_i c_i))^k_i).

    K: (n_dirs, ...) speed ratios per simulated direction (NaN outside the map); sector_dir: (s,)
    from :func:`sector_directions`. Returns an array of K's cell shape; a cell with K = 0 in a
    sector gets no exceedance from it.
    """
    K = np.asarray(K, float)
    p = np.zeros(K.shape[1:])
    for f, c, k, j in zip(climate.frequency, climate.c, climate.k, sector_dir):
        with np.errstate(divide="ignore", invalid="ignore"):
            p = p + f * np.where(K[j] > 0, np.exp(-(threshold / (K[j] * c)) ** k), 0.0)
    return np.where(np.all(np.isfinite(K), axis=0), p, np.nan)


def comfort_classes(K: np.ndarray, climate: Climate, sector_dir: np.ndarray, criteria: dict = LAWSON_LDDC):
    """(class code per cell (int, 0 where K is NaN), unsafe per cell (bool), {name: exceedance array})."""
    K = np.asarray(K, float)
    valid = np.all(np.isfinite(K), axis=0)
    cls = np.zeros(K.shape[1:], np.int32)
    todo = valid.copy()
    probs = {}
    for crit in criteria["classes"]:
        if np.isfinite(crit.threshold):
            p = exceedance(K, climate, sector_dir, crit.threshold)
            probs[crit.name] = p
            hit = todo & (p < crit.limit)
        else:
            hit = todo
        cls[hit] = crit.code
        todo &= ~hit
    safety = criteria.get("safety")
    unsafe = np.zeros(K.shape[1:], bool)
    if safety is not None:
        p = exceedance(K, climate, sector_dir, safety.threshold)
        probs[safety.name] = p
        unsafe = valid & (p > safety.limit)
    return cls, unsafe, probs
