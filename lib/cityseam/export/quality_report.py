"""The quality report of a surface: Qt histograms (the paper's Figs. 7-8), a rendered picture and
DIR/report.html.

Histograms are drawn with matplotlib's Agg backend (no display needed); the picture of the surface
with the compiled z-buffer (cityseam.native.raster) when it is built, else with matplotlib too.
The statistics themselves come from :mod:`cityseam.surface.quality`.
"""
from __future__ import annotations

import html
import json
import os

import numpy as np

from cityseam.core.geometry import norm3, triangle_cross, triangle_measures
from cityseam.core.io_util import atomic_open, atomic_path
from cityseam.core.model import Surface
from cityseam.surface.quality import COLORS, GROUPS, qt_statistics, triangle_kinds


def _plt():
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    return plt


def write_histograms(surface: Surface, outdir: str, title: str = "") -> list[str]:
    """qt_histogram.png (all triangles, by group, stacked) and qt_histogram_groups.png (one
    panel per group, share of triangles per 0.05 bin, as in the paper's Figs. 7-8)."""
    plt = _plt()
    area, q, nz = triangle_measures(surface.vertices, surface.faces)  # one gather of the corners (compiled when built)
    del area
    kind = triangle_kinds(surface, nz).astype(np.int8)  # 0, 1, 2: an eighth of the memory
    del nz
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


BASE_RGB = np.array([[0.55, 0.62, 0.36], [0.78, 0.78, 0.80], [0.80, 0.45, 0.35]])  # terrain, wall, roof
LIGHT = np.array([-0.4, 0.5, 0.77]) / np.linalg.norm([-0.4, 0.5, 0.77])
EDGE_SHADE = 0.85  # the mesh lines: this times the triangle's colour


def view_projection(surface: Surface, azimuth: float = 225.0, elevation: float = 35.0, chunk: int = 1 << 21,
                    rgb8: bool = False):
    """The picture's orthographic view: (sx, sy, depth, faces, colours).

    sx, sy (n,): the vertices on the screen (m, y up); depth (n,): along the looking direction (m,
    larger = farther); faces (k,3): the triangles facing the viewer (back faces culled), in the
    surface's order; colours (k,3) in [0, 1] (float32): their kind's colour (triangle_kinds) times
    the Lambert shade 0.35 + 0.65 max(0, n . light); with rgb8, those colours as the uint8 that
    native.raster makes of them (the same bytes, an eighth of the float64 temporaries it needs).
    Computed `chunk` triangles at a time (a bounded working set on a large city)."""
    V = np.asarray(surface.vertices, float).reshape(-1, 3)
    F = np.asarray(surface.faces, np.int64).reshape(-1, 3)
    patch = np.asarray(surface.patch)
    az, el = np.radians(azimuth), np.radians(elevation)
    view = -np.array([np.sin(az) * np.cos(el), np.cos(az) * np.cos(el), np.sin(el)])  # looking direction
    right = np.array([np.cos(az), -np.sin(az), 0.0])
    up = np.cross(right, view)
    P = V - (V.mean(axis=0) if len(V) else 0.0)
    sx, sy, depth = P @ right, P @ up, P @ view
    del P  # (n,3): not needed while the triangles are culled and shaded
    faces, cols = [], []
    for a in range(0, len(F), chunk):
        f = F[a:a + chunk]
        nx, ny, nz = triangle_cross(V, f)
        keep = np.flatnonzero(nx * view[0] + ny * view[1] + nz * view[2] < 0)  # facing the viewer
        nx, ny, nz = nx[keep], ny[keep], nz[keep]
        length = np.maximum(norm3(nx, ny, nz), 1e-300)
        part = Surface(vertices=V, faces=f[keep], patch=patch[a:a + chunk][keep], patch_names=surface.patch_names)
        kind = triangle_kinds(part, np.abs(nz) / length)
        shade = 0.35 + 0.65 * np.clip((nx * LIGHT[0] + ny * LIGHT[1] + nz * LIGHT[2]) / length, 0, 1)
        faces.append(part.faces)
        col = np.clip(BASE_RGB[kind] * shade[:, None], 0, 1).astype(np.float32)
        cols.append(np.rint(np.clip(col.astype(np.float64), 0.0, 1.0) * 255.0).astype(np.uint8) if rgb8 else col)
    if not faces:
        return sx, sy, depth, np.zeros((0, 3), np.int64), np.zeros((0, 3), np.uint8 if rgb8 else np.float32)
    return sx, sy, depth, np.concatenate(faces), np.concatenate(cols)


def _fit(sx: np.ndarray, sy: np.ndarray, width: int, height: int, margin: int):
    """Pixel coordinates (x right, y down) of screen points, scaled (aspect equal) and centred to
    fill the image inside a margin of `margin` pixels."""
    if not len(sx):
        return sx, sy
    x0, x1, y0, y1 = sx.min(), sx.max(), sy.min(), sy.max()
    w, h = max(width - 2 * margin, 1), max(height - 2 * margin, 1)
    scale = min(w / max(x1 - x0, 1e-300), h / max(y1 - y0, 1e-300))
    px = (sx - 0.5 * (x0 + x1)) * scale + 0.5 * width
    py = (0.5 * (y0 + y1) - sy) * scale + 0.5 * height
    return px, py


def draw_triangles(px, py, depth, F, col, width: int, height: int, engine: str = "auto", dpi: float = 110,
                   ss: int = 3, edge_px: float = 0.2) -> np.ndarray:
    """(height, width, 3) uint8 RGB on white: triangles F over pixel coordinates px, py (x right,
    y down) with per-vertex depth (larger = farther) and per-triangle colours col (floats in [0, 1],
    or uint8 0-255).

    engine "native": the compiled z-buffer (cityseam.native.raster, ss x ss samples per pixel,
    mesh lines EDGE_SHADE x the colour within edge_px of an edge); "matplotlib": a PolyCollection
    drawn far first by mean depth (painter's algorithm, 0.05 pt edges); "auto": native when built."""
    if engine not in ("auto", "native", "matplotlib"):
        raise ValueError(f"engine must be 'auto', 'native' or 'matplotlib', not {engine!r}")
    from cityseam import native

    F = np.asarray(F, np.int64).reshape(-1, 3)
    if engine == "native" or (engine == "auto" and native.available()):
        xyz = np.stack([px, py, depth], axis=1)
        return native.raster(xyz, F, col, width, height, ss=ss, edge_px=edge_px, edge_shade=EDGE_SHADE)
    plt = _plt()
    from matplotlib.collections import PolyCollection

    col = np.asarray(col)
    col = (col / 255.0 if col.dtype == np.uint8 else np.asarray(col, float)).reshape(-1, 3)

    order = np.argsort(-np.asarray(depth)[F].mean(axis=1), kind="stable") if len(F) else np.zeros(0, np.int64)
    F, col = F[order], col[order]
    fig = plt.figure(figsize=(width / dpi, height / dpi), dpi=dpi, facecolor="white")
    ax = fig.add_axes((0, 0, 1, 1))
    ax.add_collection(PolyCollection(np.stack([px[F], py[F]], axis=2), facecolors=col,
                                     edgecolors=col * EDGE_SHADE, linewidths=0.05))
    ax.set_xlim(0, width)
    ax.set_ylim(height, 0)
    ax.axis("off")
    fig.canvas.draw()
    img = np.asarray(fig.canvas.buffer_rgba())[:height, :width, :3]
    plt.close(fig)
    out = np.full((height, width, 3), 255, np.uint8)  # the canvas may round its size down a pixel
    out[:img.shape[0], :img.shape[1]] = img
    return out


def render_surface(surface: Surface, path: str, azimuth: float = 225.0, elevation: float = 35.0,
                   size: tuple[float, float] = (10, 7), dpi: float = 110, engine: str = "auto") -> str:
    """An oblique shaded picture of the surface (PNG, size x dpi pixels, white background): the
    front faces (back faces culled) with Lambert shading in their kind's colour, fitted to the image
    (aspect equal), hidden surfaces removed by the compiled z-buffer when built (``make native``),
    else by matplotlib's painter's algorithm (engine: see draw_triangles).

    azimuth: degrees clockwise from north the viewer looks *from*; elevation: degrees above
    the horizon.
    """
    import matplotlib.image as mpimg

    width, height = int(round(size[0] * dpi)), int(round(size[1] * dpi))
    from cityseam import native

    sx, sy, depth, F, col = view_projection(surface, azimuth, elevation,
                                            rgb8=engine == "native" or (engine == "auto" and native.available()))
    px, py = _fit(sx, sy, width, height, margin=int(round(0.02 * max(width, height))))
    img = draw_triangles(px, py, depth, F, col, width, height, engine=engine, dpi=dpi)
    with atomic_path(path) as tmp:
        mpimg.imsave(tmp, img, format="png", pil_kwargs={"compress_level": 3})  # 6 (the default): smaller, slower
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

    surface_report: the report's "surface" section (from cityseam.surface.stitch.build_surface);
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
        qrows.append([g, s.get("count"), s.get("mean"), s.get("min"), s.get("p5"), s.get("below_0_3"),
                      s.get("below_0_1")])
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
    extra = {k: surface_report.get(k) for k in ("excluded", "hairline_gaps", "poor_triangles", "broken_edges", "lifted",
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
