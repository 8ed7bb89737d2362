"""The validation pictures (matplotlib, Agg): predicted against measured with the hit band, and the error map."""
from __future__ import annotations

import numpy as np

from cityseam.core.io_util import atomic_open

from .scores import D_RELATIVE, hits

UNITS = {"U": "m/s", "V": "m/s", "W": "m/s", "speed": "m/s", "velocity_ratio": "-", "k": "m²/s²", "Vs": "m/s"}


def _figure(*args, **kwargs):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt, plt.figure(*args, **kwargs)


def _save(plt, fig, path: str) -> None:
    with atomic_open(path, "wb") as fh:
        fig.savefig(fh, format="png", dpi=110)
    plt.close(fig)


def scatter_png(path: str, series: dict, title: str) -> None:
    """One panel per quantity: predicted against measured, the 1:1 line, the +-25 % lines and the hit band.

    series: {quantity: (measured (n,), predicted (n,), W, score dict)}.
    """
    n = len(series)
    cols = min(n, 3)
    rows = (n + cols - 1) // cols
    plt, fig = _figure(figsize=(4.2 * cols, 4.0 * rows))
    for i, (q, (M, P, w, sc)) in enumerate(series.items()):
        ax = fig.add_subplot(rows, cols, i + 1)
        ok = np.isfinite(M) & np.isfinite(P)
        M, P = M[ok], P[ok]
        lo = float(min(M.min(), P.min(), 0.0)) if len(M) else 0.0
        hi = float(max(M.max(), P.max())) if len(M) else 1.0
        pad = 0.05 * (hi - lo or 1.0)
        lo, hi = lo - pad, hi + pad
        x = np.linspace(lo, hi, 400)
        band = np.maximum(D_RELATIVE * np.abs(x), w)
        ax.fill_between(x, x - band, x + band, color="0.88", label=f"hit: ±25 % or ±W (W = {w:.3g})")
        ax.plot(x, x, "k-", lw=0.8, label="1:1")
        ax.plot(x, (1 + D_RELATIVE) * x, "k--", lw=0.6, label="±25 %")
        ax.plot(x, (1 - D_RELATIVE) * x, "k--", lw=0.6)
        hit = hits(P, M, w)
        ax.scatter(M[hit], P[hit], s=10, c="tab:blue", label="hit")
        ax.scatter(M[~hit], P[~hit], s=10, c="tab:red", label="miss")
        ax.set_xlim(lo, hi)
        ax.set_ylim(lo, hi)
        ax.set_aspect("equal")
        unit = UNITS.get(q, "")
        ax.set_xlabel(f"measured {q} ({unit})")
        ax.set_ylabel(f"CitySeam {q} ({unit})")
        ax.set_title(f"{q}: q {sc['q']:.2f}  FAC2 {sc['FAC2']:.2f}  R {sc['R']:.2f}  (n {sc['n']})", fontsize=9)
        if i == 0:
            ax.legend(fontsize=7, loc="upper left")
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    _save(plt, fig, path)


def error_map_png(path: str, xyz: np.ndarray, error: np.ndarray, boxes: list, title: str, label: str) -> None:
    """Plan (x-y) and side (x-z) views of the points (n,3, case frame m) coloured by ``error`` (n,), NaN drawn as
    open circles, over the building outlines (reader.Box); the larger errors are drawn on top."""
    plt, fig = _figure(figsize=(11, 4.8))
    lim = float(np.nanmax(np.abs(error))) if np.any(np.isfinite(error)) else 1.0
    order = np.argsort(np.where(np.isfinite(error), np.abs(error), -1.0))
    views = (("plan view", 0, 1, "x (m)", "y (m)"), ("side view", 0, 2, "x (m)", "z (m)"))
    sc = None
    for i, (name, a, b, xl, yl) in enumerate(views):
        ax = fig.add_subplot(1, 2, i + 1)
        for bx in boxes:
            ax.add_patch(plt.Rectangle((bx.lo[a], bx.lo[b]), bx.hi[a] - bx.lo[a], bx.hi[b] - bx.lo[b],
                                       fc="0.75", ec="k", lw=1.0))
        nan = ~np.isfinite(error[order])
        p = xyz[order]
        ax.scatter(p[nan, a], p[nan, b], s=22, facecolors="none", edgecolors="0.4", label="not scored")
        sc = ax.scatter(p[~nan, a], p[~nan, b], c=error[order][~nan], s=22, cmap="RdBu_r", vmin=-lim, vmax=lim,
                        edgecolors="k", linewidths=0.3)
        ax.set_aspect("equal")
        ax.set_xlabel(xl)
        ax.set_ylabel(yl)
        ax.set_title(name, fontsize=9)
        ax.autoscale_view()
    if sc is not None:
        fig.colorbar(sc, ax=fig.axes, shrink=0.85, label=label)
    fig.suptitle(title, fontsize=10)
    _save(plt, fig, path)
