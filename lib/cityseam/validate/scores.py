"""Validation metrics of predicted (P) against measured (M) values: hit rate q, FAC2, R, NMSE, FB.

All take two (n,) arrays of the same quantity and unit and ignore pairs where either is NaN.

* hit rate q (VDI 3783-9): the fraction of pairs with |P - M| <= D |M| or |P - M| <= W, D = 0.25 and W
  an absolute allowance per quantity (:data:`W_FACTORS`); the usual acceptance is q >= 0.66 for velocity;
* FAC2: the fraction with 0.5 <= P / M <= 2 (a pair with M = 0 counts only if P = 0 too);
* R: Pearson's correlation coefficient;
* NMSE = mean((P - M)^2) / (mean(P) mean(M)): 0 for a perfect prediction;
* FB = (mean(M) - mean(P)) / (0.5 (mean(M) + mean(P))): > 0 when the model predicts too little.

NMSE and FB assume one sign (speeds, k); for a velocity component whose mean is near zero they are
dominated by that mean and carry little meaning (the hit rate and R do not have this problem).
"""
from __future__ import annotations

import math

import numpy as np

D_RELATIVE = 0.25
"""VDI 3783-9's relative allowance D."""
W_FACTORS = {"U": 0.05, "V": 0.05, "W": 0.05, "speed": 0.05, "velocity_ratio": 0.05, "k": 0.01, "Vs": 0.05}
"""The absolute allowance W of each quantity as a multiple of its reference scale: velocities (m/s) 0.05 U_H
(VDI 3783-9's 0.05 for velocities normalised by the reference speed), the velocity ratio 0.05, k (m^2/s^2)
0.01 U_H^2 (CitySeam's choice: VDI 3783-9 gives none for k; it is about the tunnel's repeatability of k
near the ground in Case A)."""
ACCEPT_Q = 0.66
"""The usual acceptance level of the velocity hit rate."""


def _pairs(predicted, measured) -> tuple[np.ndarray, np.ndarray]:
    P, M = np.asarray(predicted, float).ravel(), np.asarray(measured, float).ravel()
    if P.shape != M.shape:
        raise ValueError(f"predicted {P.shape} and measured {M.shape} differ in length")
    ok = np.isfinite(P) & np.isfinite(M)
    return P[ok], M[ok]


def hits(predicted, measured, w: float, d: float = D_RELATIVE) -> np.ndarray:
    """(n,) bool per pair (NaN pairs are False): |P - M| <= d |M| or |P - M| <= w."""
    P, M = np.asarray(predicted, float), np.asarray(measured, float)
    with np.errstate(invalid="ignore"):
        err = np.abs(P - M)
        return np.isfinite(err) & ((err <= d * np.abs(M)) | (err <= w))


def hit_rate(predicted, measured, w: float, d: float = D_RELATIVE) -> float:
    """q: the fraction of the valid pairs that hit (VDI 3783-9); NaN when there is no pair."""
    P, M = _pairs(predicted, measured)
    return float(np.mean(hits(P, M, w, d))) if len(P) else math.nan


def fac2(predicted, measured) -> float:
    """The fraction of valid pairs with 0.5 <= P / M <= 2; NaN when there is no pair."""
    P, M = _pairs(predicted, measured)
    if not len(P):
        return math.nan
    with np.errstate(divide="ignore", invalid="ignore"):
        r = np.where(M != 0, P / np.where(M != 0, M, 1.0), np.where(P == 0, 1.0, np.inf))
    return float(np.mean((r >= 0.5) & (r <= 2.0)))


def correlation(predicted, measured) -> float:
    """Pearson's R of the valid pairs; NaN with fewer than 2 pairs or a constant series."""
    P, M = _pairs(predicted, measured)
    if len(P) < 2 or np.std(P) == 0 or np.std(M) == 0:
        return math.nan
    return float(np.corrcoef(P, M)[0, 1])


def nmse(predicted, measured) -> float:
    """mean((P - M)^2) / (mean(P) mean(M)); NaN without pairs or when a mean is 0."""
    P, M = _pairs(predicted, measured)
    den = float(np.mean(P) * np.mean(M)) if len(P) else 0.0
    return float(np.mean((P - M) ** 2) / den) if den != 0 else math.nan


def fractional_bias(predicted, measured) -> float:
    """(mean(M) - mean(P)) / (0.5 (mean(M) + mean(P))); NaN without pairs or when the sum of the means is 0."""
    P, M = _pairs(predicted, measured)
    s = float(np.mean(M) + np.mean(P)) if len(P) else 0.0
    return float((np.mean(M) - np.mean(P)) / (0.5 * s)) if s != 0 else math.nan


def score(predicted, measured, w: float) -> dict:
    """{"n", "q", "FAC2", "R", "NMSE", "FB", "W"} of the valid pairs (see the module doc)."""
    P, M = _pairs(predicted, measured)
    return {"n": int(len(P)), "q": hit_rate(P, M, w), "FAC2": fac2(P, M), "R": correlation(P, M),
            "NMSE": nmse(P, M), "FB": fractional_bias(P, M), "W": float(w)}
