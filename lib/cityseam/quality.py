"""Triangle quality of a surface: statistics, histograms (the paper's Figs. 7-8), a rendered
picture and DIR/report.html.

Qt = 2 r_in / R_circ (1 equilateral, 0 degenerate; cityseam.geometry.triangle_quality).
Groups: terrain (patch 0), walls (building triangles with |n_z| < 0.1), roofs (the other
building triangles: roofs, steps, floating undersides), buildings (walls + roofs).
Pictures are drawn with matplotlib's Agg backend (no display needed).
"""
from __future__ import annotations

import html
import json
import os

import numpy as np

from .geometry import norm3, quality_summary, triangle_cross, triangle_quality
from .io_util import atomic_open, atomic_path
from .model import Surface

GROUPS = ("terrain", "walls", "roofs")
COLORS = {"terrain": "#8c9f5b", "walls": "#9a9a9a", "roofs": "#c46a4a"}


def triangle_kinds(surface: Surface, nz: np.ndarray = None) -> np.ndarray:
    """(m,) int: 0 terrain, 1 wall (|n_z| < 0.1), 2 roof / other building triangle. nz: the unit
    normals' |z| (geometry.triangle_measures) when the caller has them."""
    if nz is None:
        nx, ny, nz = triangle_cross(surface.vertices, surface.faces)
        nz = np.abs(nz) / np.maximum(norm3(nx, ny, nz), 1e-300)
    kind = np.where(nz < 0.1, 1, 2)
    kind[np.asarray(surface.patch) == 0] = 0
    return kind


def qt_statistics(surface: Surface, q: np.ndarray = None, nz: np.ndarray = None) -> dict:
    """{mean, min, p5, below_0_3, below_0_1, count} overall and under terrain/walls/roofs/buildings.

    q: the triangles' Qt (triangle_quality), nz: their unit normals' |z|, when the caller has them."""
    q = triangle_quality(surface.vertices, surface.faces) if q is None else q
    kind = triangle_kinds(surface, nz)
    out = quality_summary(q)
    for i, g in enumerate(GROUPS):
        out[g] = quality_summary(q[kind == i])
    out["buildings"] = quality_summary(q[kind > 0])
    return out


def _plt():
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    return plt


def write_histograms(surface: Surface, outdir: str, title: str = "") -> list[str]:
    """qt_histogram.png (all triangles, by group, stacked) and qt_histogram_groups.png (one
    panel per group, share of triangles per 0.05 bin, as in the paper's Figs. 7-8)."""
    plt = _plt()
    q = triangle_quality(surface.vertices, surface.faces)
    kind = triangle_kinds(surface)
    bins = np.linspace(0, 1, 21)
    paths = []

    fig, ax = plt.subplots(figsize=(7, 4), dpi=110)
    data = [q[kind == i] for i in range(3)]
    ax.hist(data, bins=bins, stacked=True, color=[COLORS[g] for g in GROUPS],
            label=[f"{g} ({len(d)})" for g, d in zip(GROUPS, data)], edgecolor="white", linewidth=0.4)
    ax.set_xlabel("triangle quality Qt = 2 r / R")
    ax.set_ylabel("triangles")
    ax.set_xlim(0, 1)
    ax.set_title(title or f"Qt of {len(q)} triangles (mean {q.mean():.3f}, min {q.min():.3f})" if len(q) else "")
    ax.legend(loc="upper left")
    fig.tight_layout()
    p = os.path.join(outdir, "qt_histogram.png")
    with atomic_path(p) as tmp:
        fig.savefig(tmp, format="png")
    plt.close(fig)
    paths.append(p)

    fig, axes = plt.subplots(1, 3, figsize=(11, 3.4), dpi=110, sharey=True)
    for i, (g, ax) in enumerate(zip(GROUPS, axes)):
        d = q[kind == i]
        if len(d):
            w = np.full(len(d), 100.0 / len(d))
            ax.hist(d, bins=bins, weights=w, color=COLORS[g], edgecolor="white", linewidth=0.4)
            ax.set_title(f"{g}: {len(d)} triangles, mean {d.mean():.3f}")
        else:
            ax.set_title(f"{g}: none")
        ax.set_xlim(0, 1)
        ax.set_xlabel("Qt")
    axes[0].set_ylabel("% of triangles")
    fig.tight_layout()
    p = os.path.join(outdir, "qt_histogram_groups.png")
    with atomic_path(p) as tmp:
        fig.savefig(tmp, format="png")
    plt.close(fig)
    paths.append(p)
    return paths


def render_surface(surface: Surface, path: str, azimuth: float = 225.0, elevation: float = 35.0,
                   size: tuple[float, float] = (10, 7)) -> str:
    """An oblique shaded picture of the surface (painter's algorithm, Lambert shading).

    azimuth: degrees clockwise from north the viewer looks *from*; elevation: degrees above
    the horizon.
    """
    plt = _plt()
    from matplotlib.collections import PolyCollection

    V = np.asarray(surface.vertices, float)
    F = np.asarray(surface.faces, np.int64)
    az, el = np.radians(azimuth), np.radians(elevation)
    view = -np.array([np.sin(az) * np.cos(el), np.cos(az) * np.cos(el), np.sin(el)])  # looking direction
    right = np.array([np.cos(az), -np.sin(az), 0.0])
    up = np.cross(right, view)
    c = V.mean(axis=0)
    P = V - c
    sx, sy, depth = P @ right, P @ up, P @ view
    tri_depth = depth[F].mean(axis=1)
    order = np.argsort(-tri_depth)  # far first
    n = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])
    n /= np.maximum(np.linalg.norm(n, axis=1), 1e-300)[:, None]
    light = np.array([-0.4, 0.5, 0.77])
    light /= np.linalg.norm(light)
    shade = 0.35 + 0.65 * np.clip(n @ light, 0, 1)
    kind = triangle_kinds(surface)
    base = np.array([[0.55, 0.62, 0.36], [0.78, 0.78, 0.80], [0.80, 0.45, 0.35]])[kind]
    col = np.clip(base * shade[:, None], 0, 1)
    facing = (n @ view) < 0
    keep = order[facing[order]]
    polys = np.stack([sx[F[keep]], sy[F[keep]]], axis=2)
    fig, ax = plt.subplots(figsize=size, dpi=110)
    ax.add_collection(PolyCollection(polys, facecolors=col[keep], edgecolors=col[keep] * 0.85, linewidths=0.05))
    ax.set_xlim(sx.min(), sx.max())
    ax.set_ylim(sy.min(), sy.max())
    ax.set_aspect("equal")
    ax.axis("off")
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png")
    plt.close(fig)
    return path


def _table(rows: list[list], header: list[str]) -> str:
    h = "".join(f"<th>{html.escape(str(c))}</th>" for c in header)
    body = "".join("<tr>" + "".join(f"<td>{html.escape(_fmt(c))}</td>" for c in r) + "</tr>" for r in rows)
    return f"<table><thead><tr>{h}</tr></thead><tbody>{body}</tbody></table>"


def _fmt(v) -> str:
    if isinstance(v, float):
        return f"{v:.4g}"
    if v is None:
        return "-"
    return str(v)


def write_report_html(outdir: str, surface: Surface, surface_report: dict, accounting: dict | None = None,
                      title: str = "CitySeam surface") -> str:
    """DIR/report.html: checks, Qt table, histograms, a rendered picture and the footprint accounting.

    surface_report: the report's "surface" section (from cityseam.stitch.build_surface);
    accounting: the footprint accounting dict (e.g. the report's "footprints" section) shown as
    a key/value table (nested dicts flattened).
    """
    os.makedirs(outdir, exist_ok=True)
    imgs = write_histograms(surface, outdir)
    imgs.append(render_surface(surface, os.path.join(outdir, "surface.png")))
    qt = surface_report.get("qt") or qt_statistics(surface)
    checks = [[k, surface_report.get(k)] for k in ("triangles", "vertices", "boundary_loops", "non_manifold_edges",
                                                    "inconsistent_edges", "self_intersections", "degenerate")]
    qrows = []
    for g in ("all",) + GROUPS + ("buildings",):
        s = qt if g == "all" else qt.get(g, {})
        qrows.append([g, s.get("count"), s.get("mean"), s.get("min"), s.get("p5"), s.get("below_0_3"), s.get("below_0_1")])
    parts = [f"<h1>{html.escape(title)}</h1>",
             "<h2>Checks</h2>", _table(checks, ["check", "value"]),
             "<h2>Triangle quality Qt = 2r/R</h2>",
             _table(qrows, ["group", "triangles", "mean", "min", "p5", "< 0.3", "< 0.1"]),
             "<p>Targets: mean &ge; 0.85 overall, &ge; 0.80 on buildings, none below 0.1. "
             "For comparison (paper): 0.81 for its method, 0.63 for ArcGIS.</p>"]
    for p in imgs:
        parts.append(f'<p><img src="{html.escape(os.path.basename(p))}" style="max-width:100%"></p>')
    if accounting:
        flat = []

        def walk(prefix, d):
            for k, v in d.items():
                if isinstance(v, dict):
                    walk(f"{prefix}{k}.", v)
                elif isinstance(v, list) and v and isinstance(v[0], dict):
                    flat.append([f"{prefix}{k}", f"{len(v)} entries"])
                else:
                    flat.append([f"{prefix}{k}", v if not isinstance(v, list) else json.dumps(v)[:200]])
        walk("", accounting)
        parts += ["<h2>Footprint accounting</h2>", _table(flat, ["item", "value"])]
    extra = {k: surface_report.get(k) for k in ("excluded", "hairline_gaps", "poor_triangles", "lifted",
                                                "terrain_fit", "seam", "timings", "triangulator", "notes")
             if k in surface_report}
    parts += ["<h2>Details</h2>", f"<pre>{html.escape(json.dumps(extra, indent=1, default=str))}</pre>"]
    style = ("body{font-family:sans-serif;max-width:1100px;margin:2em auto}table{border-collapse:collapse}"
             "td,th{border:1px solid #ccc;padding:2px 8px;text-align:right}th{background:#eee}")
    doc = (f"<!DOCTYPE html><html><head><meta charset='utf-8'><title>{html.escape(title)}</title>"
           f"<style>{style}</style></head><body>{''.join(parts)}</body></html>\n")
    path = os.path.join(outdir, "report.html")
    with atomic_open(path, "w", encoding="utf-8") as fh:
        fh.write(doc)
    return path
