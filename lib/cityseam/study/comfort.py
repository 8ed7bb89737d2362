"""Pedestrian wind-comfort maps from the solved cases of a wind study.

``write_comfort(DIR)`` reads each case's last time folder (U) and its mesh (cell centres from
constant/polyMesh points/faces/owner/neighbour), and samples the speed ratio
K = |U| / U_ref (U_ref = [case] u_ref at z_ref) at ``[study] height`` m above the terrain on a
regular grid of ``[study] resolution`` m. The grid covers the buildings' bounding box plus
:data:`MARGIN_CELLS` cells on each side; grid points inside a building (under a roof of the mesh's
building patches) are masked. The terrain height at a grid point is interpolated linearly in the
terrain patch triangle above which it lies (sloped ground is followed), and U at the point is the
inverse-distance (1/d^2) mean of the :data:`NEIGHBOURS` nearest cell centres.

With ``[study] climate`` (see :mod:`.climate`) each grid cell also gets the exceedance
probability of every criterion's threshold and its comfort class (:data:`.climate.LAWSON_LDDC`).

Outputs in ``DIR/comfort/`` (replaced as a whole), georeferenced in the run's CRS (the frame's
origin added back; pixel size ``resolution``, north up):

* ``speed_ratio_dir_NNN.tif`` (float32, nodata -9999) and ``speed_ratio_dir_NNN.png`` per direction;
* with a climate: ``comfort.tif`` (band 1: class code with a colour table, 0 = no data; band 2: 1
  where the safety criterion fails), ``comfort.geojson`` (one polygon per connected area of a class,
  properties ``class`` and ``name``; unsafe areas with class 9), ``comfort.png``;
* ``comfort.json``: the grid, per direction the K statistics, per class its area fraction.
"""
from __future__ import annotations

import json
import os
import re
from typing import Optional

import numpy as np

from cityseam.core.io_util import atomic_dir, atomic_open
from cityseam.core.model import CitySeamError

from .cases import case_dirs, case_name, load_study
from .climate import LAWSON_LDDC, comfort_classes, read_climate, sector_directions

MARGIN_CELLS = 10  # grid cells around the buildings' bounding box
NEIGHBOURS = 8  # cell centres in the inverse-distance interpolation
NODATA = -9999.0


# ---------------------------------------------------------------- reading OpenFOAM ascii files

def _foam_list(text: str, source: str) -> str:
    """The body between the outer parentheses of the first list of an OpenFOAM ascii file (after FoamFile)."""
    body = text.split("}", 1)[1] if "FoamFile" in text else text
    m = re.search(r"^\s*(\d+)\s*\(", body, re.M)
    if not m:
        raise CitySeamError(f"{source}: no list found (an ascii OpenFOAM file was expected)")
    end = body.rfind(")")
    return body[m.end():end]


def read_points(path: str) -> np.ndarray:
    """(n,3) points of a polyMesh ``points`` file (ascii)."""
    body = _foam_list(open(path).read(), path).replace("(", " ").replace(")", " ")
    return np.array(body.split(), float).reshape(-1, 3)


def read_labels(path: str) -> np.ndarray:
    """(n,) the labels of a polyMesh ``owner`` or ``neighbour`` file (ascii)."""
    return np.array(_foam_list(open(path).read(), path).split(), np.int64)


def read_faces(path: str) -> list:
    """A polyMesh ``faces`` file (ascii): an (f,m) array when all faces have m vertices, else a list of arrays."""
    tok = np.array(_foam_list(open(path).read(), path).replace("(", " ").replace(")", " ").split(), np.int64)
    m = int(tok[0])
    if len(tok) % (m + 1) == 0 and np.all(tok[::m + 1] == m):
        return tok.reshape(-1, m + 1)[:, 1:]
    faces, i = [], 0
    while i < len(tok):
        n = int(tok[i])
        faces.append(tok[i + 1:i + 1 + n])
        i += n + 1
    return faces


def cell_centres(polymesh: str) -> np.ndarray:
    """(c,3) an approximate centre per cell: the mean of its faces' vertex means (exact for tetrahedra)."""
    pts = read_points(os.path.join(polymesh, "points"))
    faces = read_faces(os.path.join(polymesh, "faces"))
    owner = read_labels(os.path.join(polymesh, "owner"))
    nei = read_labels(os.path.join(polymesh, "neighbour"))
    if isinstance(faces, np.ndarray):
        fc = pts[faces].mean(axis=1)
    else:
        fc = np.array([pts[f].mean(axis=0) for f in faces])
    n = int(max(owner.max(), nei.max() if len(nei) else 0)) + 1
    acc = np.zeros((n, 3))
    cnt = np.zeros(n)
    np.add.at(acc, owner, fc)
    np.add.at(cnt, owner, 1)
    np.add.at(acc, nei, fc[:len(nei)])
    np.add.at(cnt, nei, 1)
    return acc / cnt[:, None]


def last_time(case: str) -> Optional[str]:
    """The case's latest time folder holding U (not 0), or None when the case has not been solved."""
    times = []
    for d in os.listdir(case):
        try:
            t = float(d)
        except ValueError:
            continue
        if t > 0 and os.path.exists(os.path.join(case, d, "U")):
            times.append((t, d))
    return os.path.join(case, max(times)[1]) if times else None


def read_internal_vector(path: str, n_cells: int) -> np.ndarray:
    """(c,3) the internalField of a volVectorField file (ascii, uniform or nonuniform)."""
    text = open(path).read()
    m = re.search(r"internalField\s+(.*?)\bboundaryField", text, re.S)
    if not m:
        raise CitySeamError(f"{path}: no internalField")
    body = m.group(1)
    if body.lstrip().startswith("uniform"):
        v = np.array(body.split("(", 1)[1].split(")", 1)[0].split(), float)
        return np.tile(v, (n_cells, 1))
    vals = np.array(_foam_list(body.split(">", 1)[1], path).replace("(", " ").replace(")", " ").split(), float)
    vals = vals.reshape(-1, 3)
    if len(vals) != n_cells:
        raise CitySeamError(f"{path}: {len(vals)} values for {n_cells} cells (mesh and fields do not match)")
    return vals


# ---------------------------------------------------------------- the sampling grid

class Grid:
    """A north-up grid: cell (j, i) centre at (x0 + (i + 0.5) res, y1 - (j + 0.5) res), local frame (m)."""

    def __init__(self, x0: float, y1: float, res: float, nx: int, ny: int):
        self.x0, self.y1, self.res, self.nx, self.ny = x0, y1, res, nx, ny

    def centres(self) -> tuple[np.ndarray, np.ndarray]:
        """(ny,nx) x and y of the cell centres."""
        x = self.x0 + (np.arange(self.nx) + 0.5) * self.res
        y = self.y1 - (np.arange(self.ny) + 0.5) * self.res
        return np.meshgrid(x, y)

    def geotransform(self, origin) -> tuple:
        return (self.x0 + origin[0], self.res, 0.0, self.y1 + origin[1], 0.0, -self.res)

    def extent(self, origin) -> list[float]:
        """[xmin, xmax, ymin, ymax] in the CRS (matplotlib's imshow extent)."""
        return [self.x0 + origin[0], self.x0 + self.nx * self.res + origin[0],
                self.y1 - self.ny * self.res + origin[1], self.y1 + origin[1]]


def raster_triangles(tri: np.ndarray, grid: Grid) -> np.ndarray:
    """(ny,nx) the height of triangles (m,3,3) at the grid cell centres they cover (linear), NaN elsewhere."""
    out = np.full((grid.ny, grid.nx), np.nan)
    r = grid.res
    for t in tri:
        lo, hi = t[:, :2].min(axis=0), t[:, :2].max(axis=0)
        i0, i1 = max(int(np.floor((lo[0] - grid.x0) / r - 0.5)), 0), min(int(np.ceil((hi[0] - grid.x0) / r)), grid.nx)
        j0, j1 = max(int(np.floor((grid.y1 - hi[1]) / r - 0.5)), 0), min(int(np.ceil((grid.y1 - lo[1]) / r)), grid.ny)
        if i0 >= i1 or j0 >= j1:
            continue
        x = grid.x0 + (np.arange(i0, i1) + 0.5) * r
        y = grid.y1 - (np.arange(j0, j1) + 0.5) * r
        X, Y = np.meshgrid(x, y)
        (ax, ay, az), (bx, by, bz), (cx, cy, cz) = t
        det = (by - cy) * (ax - cx) + (cx - bx) * (ay - cy)
        if abs(det) < 1e-12:
            continue
        l1 = ((by - cy) * (X - cx) + (cx - bx) * (Y - cy)) / det
        l2 = ((cy - ay) * (X - cx) + (ax - cx) * (Y - cy)) / det
        l3 = 1.0 - l1 - l2
        eps = -1e-9
        inside = (l1 >= eps) & (l2 >= eps) & (l3 >= eps)
        if inside.any():
            win = out[j0:j1, i0:i1]
            win[inside] = (l1 * az + l2 * bz + l3 * cz)[inside]
    return out


def _boundary_triangles(polymesh: str, names) -> np.ndarray:
    """(m,3,3) the triangles of the patches ``names`` (a predicate on the name) of a polyMesh."""
    text = open(os.path.join(polymesh, "boundary")).read()
    pts = read_points(os.path.join(polymesh, "points"))
    faces = read_faces(os.path.join(polymesh, "faces"))
    tris = []
    for name, body in re.findall(r"^\s*(\w+)\s*\{([^}]*)\}", text.split("(", 1)[1], re.M):
        if not names(name):
            continue
        n = int(re.search(r"nFaces\s+(\d+)", body).group(1))
        s = int(re.search(r"startFace\s+(\d+)", body).group(1))
        sel = faces[s:s + n]
        if isinstance(sel, np.ndarray) and sel.shape[1] == 3:
            tris.append(pts[sel])
        else:  # fan-triangulate polygons
            for f in sel:
                tris.append(np.array([[pts[f[0]], pts[f[k]], pts[f[k + 1]]] for k in range(1, len(f) - 1)]))
    return np.concatenate(tris) if tris else np.zeros((0, 3, 3))


def _is_building(name: str) -> bool:
    return name == "buildings" or name.startswith("building_")


def site_grid(polymesh: str, resolution: float) -> tuple[Grid, np.ndarray, np.ndarray, np.ndarray]:
    """(grid, terrain height (ny,nx), inside-building mask (ny,nx), building roofs (m,3,3)) from a polyMesh."""
    btri = _boundary_triangles(polymesh, _is_building)
    if not len(btri):
        raise CitySeamError(f"{polymesh}: no building patch (buildings or building_<id>)")
    lo, hi = btri[:, :, :2].reshape(-1, 2).min(axis=0), btri[:, :, :2].reshape(-1, 2).max(axis=0)
    m = MARGIN_CELLS * resolution
    nx = int(np.ceil((hi[0] - lo[0] + 2 * m) / resolution))
    ny = int(np.ceil((hi[1] - lo[1] + 2 * m) / resolution))
    grid = Grid(float(lo[0] - m), float(hi[1] + m), resolution, nx, ny)
    ttri = _boundary_triangles(polymesh, lambda n: n == "terrain")
    keep = ((ttri[:, :, 0].max(axis=1) >= grid.x0) & (ttri[:, :, 0].min(axis=1) <= grid.x0 + nx * resolution)
            & (ttri[:, :, 1].max(axis=1) >= grid.y1 - ny * resolution) & (ttri[:, :, 1].min(axis=1) <= grid.y1))
    zt = raster_triangles(ttri[keep], grid)
    nrm = np.cross(btri[:, 1] - btri[:, 0], btri[:, 2] - btri[:, 0])
    roofs = btri[np.abs(nrm[:, 2]) > 0.1 * np.linalg.norm(nrm, axis=1)]
    inside = np.isfinite(raster_triangles(roofs, grid))
    return grid, zt, inside, roofs


def speed_ratio(case: str, grid: Grid, zt: np.ndarray, mask: np.ndarray, height: float, u_ref: float,
                centres: Optional[np.ndarray] = None) -> np.ndarray:
    """(ny,nx) K = |U| / u_ref at ``height`` m above the terrain from the case's last time; NaN where masked."""
    from scipy.spatial import cKDTree

    t = last_time(case)
    if t is None:
        raise CitySeamError(f"{case}: no solution (no time folder with U; run `cityseam solve` first)")
    if centres is None:
        centres = cell_centres(os.path.join(case, "constant", "polyMesh"))
    U = read_internal_vector(os.path.join(t, "U"), len(centres))
    X, Y = grid.centres()
    ok = np.isfinite(zt) & ~mask
    q = np.stack([X[ok], Y[ok], zt[ok] + height], axis=1)
    d, idx = cKDTree(centres).query(q, k=NEIGHBOURS)
    w = 1.0 / np.maximum(d, 1e-6) ** 2
    u = (U[idx] * w[:, :, None]).sum(axis=1) / w.sum(axis=1)[:, None]
    K = np.full(zt.shape, np.nan)
    K[ok] = np.linalg.norm(u, axis=1) / u_ref
    return K


# ---------------------------------------------------------------- GIS and picture outputs

def _srs_wkt(frame: dict) -> str:
    from osgeo import osr

    srs = osr.SpatialReference()
    if frame.get("epsg"):
        srs.ImportFromEPSG(int(frame["epsg"]))
    elif frame.get("crs_wkt"):
        srs.ImportFromWkt(frame["crs_wkt"])
    else:
        return ""
    return srs.ExportToWkt()


def _hex(c: str) -> tuple[int, int, int, int]:
    return int(c[1:3], 16), int(c[3:5], 16), int(c[5:7], 16), 255


def write_float_tif(path: str, arr: np.ndarray, grid: Grid, frame: dict, description: str) -> None:
    from osgeo import gdal

    ds = gdal.GetDriverByName("GTiff").Create(path, grid.nx, grid.ny, 1, gdal.GDT_Float32, ["COMPRESS=DEFLATE"])
    ds.SetGeoTransform(grid.geotransform(frame["origin"]))
    ds.SetProjection(_srs_wkt(frame))
    b = ds.GetRasterBand(1)
    b.SetNoDataValue(NODATA)
    b.SetDescription(description)
    b.WriteArray(np.where(np.isfinite(arr), arr, NODATA).astype(np.float32))
    ds = None


def write_class_tif(path: str, cls: np.ndarray, unsafe: np.ndarray, grid: Grid, frame: dict, criteria: dict) -> None:
    from osgeo import gdal

    ds = gdal.GetDriverByName("GTiff").Create(path, grid.nx, grid.ny, 2, gdal.GDT_Byte, ["COMPRESS=DEFLATE"])
    ds.SetGeoTransform(grid.geotransform(frame["origin"]))
    ds.SetProjection(_srs_wkt(frame))
    b = ds.GetRasterBand(1)
    b.SetNoDataValue(0)
    b.SetDescription("comfort class")
    ct = gdal.ColorTable()
    ct.SetColorEntry(0, (0, 0, 0, 0))
    names = [""] * 256
    for c in criteria["classes"]:
        ct.SetColorEntry(c.code, _hex(c.color))
        names[c.code] = c.name
    b.SetRasterColorTable(ct)
    b.SetRasterCategoryNames(names[:max(c.code for c in criteria["classes"]) + 1])
    b.WriteArray(cls.astype(np.uint8))
    b2 = ds.GetRasterBand(2)
    b2.SetDescription(f"safety: {criteria['safety'].threshold:g} m/s exceeded > {100 * criteria['safety'].limit:g} %"
                      if criteria.get("safety") else "safety")
    b2.WriteArray(unsafe.astype(np.uint8))
    ds = None


def write_class_geojson(path: str, cls: np.ndarray, unsafe: np.ndarray, grid: Grid, frame: dict,
                        criteria: dict) -> None:
    """Polygons of the connected areas of each class (and of the unsafe areas, class = safety code)."""
    from osgeo import gdal, ogr, osr

    mem = gdal.GetDriverByName("MEM").Create("", grid.nx, grid.ny, 1, gdal.GDT_Int32)
    mem.SetGeoTransform(grid.geotransform(frame["origin"]))
    wkt = _srs_wkt(frame)
    mem.SetProjection(wkt)
    srs = osr.SpatialReference()
    if wkt:
        srs.ImportFromWkt(wkt)
    drv = ogr.GetDriverByName("GeoJSON")
    out = drv.CreateDataSource(path)
    layer = out.CreateLayer("comfort", srs if wkt else None, ogr.wkbPolygon)
    layer.CreateField(ogr.FieldDefn("class", ogr.OFTInteger))
    layer.CreateField(ogr.FieldDefn("name", ogr.OFTString))
    names = {c.code: c.name for c in criteria["classes"]}
    safety = criteria.get("safety")
    layers = [cls.astype(np.int32)]
    if safety is not None:
        names[safety.code] = safety.name
        layers.append(np.where(unsafe, safety.code, 0).astype(np.int32))
    band = mem.GetRasterBand(1)
    for arr in layers:
        band.WriteArray(arr)
        mem.FlushCache()
        mask = gdal.GetDriverByName("MEM").Create("", grid.nx, grid.ny, 1, gdal.GDT_Byte)
        mask.GetRasterBand(1).WriteArray((arr > 0).astype(np.uint8))
        gdal.Polygonize(band, mask.GetRasterBand(1), layer, 0, [], callback=None)
    layer.ResetReading()
    for f in layer:
        f.SetField("name", names.get(f.GetField("class"), ""))
        layer.SetFeature(f)
    out = None


def _nice_length(width: float) -> float:
    target = width / 5
    p = 10 ** np.floor(np.log10(target))
    return float(max(m * p for m in (1, 2, 5) if m * p <= target))


def _map_axes(grid: Grid, frame: dict, roofs: np.ndarray, mask: np.ndarray, title: str):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ext = grid.extent(frame["origin"])
    fig, ax = plt.subplots(figsize=(9, 9 * grid.ny / max(grid.nx, 1) * 0.9 + 1.0), dpi=110)
    ax.imshow(np.where(mask, 1.0, np.nan), extent=ext, cmap="Greys", vmin=0, vmax=1.6, interpolation="nearest",
              zorder=3)
    ax.contour(np.where(mask, 1.0, 0.0), levels=[0.5], extent=ext, colors="k",
               linewidths=0.5, zorder=4, origin="upper")
    ax.set_xlim(ext[0], ext[1])
    ax.set_ylim(ext[2], ext[3])
    ax.set_aspect("equal")
    ax.set_title(title)
    ax.set_xlabel(f"easting (m, {frame.get('crs') or 'local'})")
    ax.set_ylabel("northing (m)")
    ax.ticklabel_format(useOffset=False, style="plain")
    # scale bar (lower left) and north arrow (upper right)
    w = ext[1] - ext[0]
    L = _nice_length(w)
    x0, y0 = ext[0] + 0.04 * w, ext[2] + 0.04 * (ext[3] - ext[2])
    ax.plot([x0, x0 + L], [y0, y0], color="k", lw=4, solid_capstyle="butt", zorder=6)
    ax.text(x0 + L / 2, y0 + 0.015 * (ext[3] - ext[2]), f"{L:g} m", ha="center", va="bottom", zorder=6,
            bbox=dict(facecolor="white", alpha=0.7, edgecolor="none"))
    ax.annotate("N", xy=(0.94, 0.95), xytext=(0.94, 0.84), xycoords="axes fraction", ha="center", va="center",
                fontsize=14, fontweight="bold", zorder=6,
                arrowprops=dict(facecolor="k", width=4, headwidth=12, headlength=10))
    return fig, ax, ext


def write_ratio_png(path: str, K: np.ndarray, grid: Grid, frame: dict, roofs, mask, wind_from: float) -> None:
    import matplotlib.pyplot as plt

    fig, ax, ext = _map_axes(grid, frame, roofs, mask, f"Speed ratio K = |U| / U_ref, wind from {wind_from:g} deg")
    vmax = max(1.0, float(np.nanpercentile(K, 99))) if np.isfinite(K).any() else 1.0
    im = ax.imshow(K, extent=ext, cmap="viridis", vmin=0, vmax=vmax, interpolation="nearest", zorder=1)
    fig.colorbar(im, ax=ax, shrink=0.7, label="K (-)")
    fig.savefig(path, bbox_inches="tight")
    plt.close(fig)


def write_class_png(path: str, cls: np.ndarray, unsafe: np.ndarray, grid: Grid, frame: dict, roofs, mask,
                    criteria: dict) -> None:
    import matplotlib.pyplot as plt
    from matplotlib.colors import ListedColormap
    from matplotlib.patches import Patch

    fig, ax, ext = _map_axes(grid, frame, roofs, mask, "Pedestrian wind comfort (Lawson LDDC)"
                             if criteria is LAWSON_LDDC else "Pedestrian wind comfort")
    classes = criteria["classes"]
    top = max(c.code for c in classes)
    colors = ["#ffffff"] * (top + 1)
    for c in classes:
        colors[c.code] = c.color
    ax.imshow(np.where(cls > 0, cls, np.nan), extent=ext, cmap=ListedColormap(colors), vmin=-0.5, vmax=top + 0.5,
              interpolation="nearest", zorder=1)
    handles = [Patch(facecolor=c.color, edgecolor="k", label=c.name if not np.isfinite(c.threshold) else
                     f"{c.name} ({c.threshold:g} m/s < {100 * c.limit:g} %)") for c in classes]
    safety = criteria.get("safety")
    if safety is not None and unsafe.any():
        ax.contourf(np.where(unsafe, 1.0, 0.0), levels=[0.5, 1.5], extent=ext,
                    colors="none", hatches=["xxx"], zorder=2, origin="upper")
    if safety is not None:
        handles.append(Patch(facecolor="white", edgecolor="k", hatch="xxx",
                             label=f"{safety.name} ({safety.threshold:g} m/s > {100 * safety.limit:g} %)"))
    handles.append(Patch(facecolor="#999999", edgecolor="k", label="buildings"))
    ax.legend(handles=handles, loc="upper left", fontsize=8, framealpha=0.85)
    fig.savefig(path, bbox_inches="tight")
    plt.close(fig)


# ---------------------------------------------------------------- the command

def write_comfort(outdir: str, criteria: dict = LAWSON_LDDC, progress=None) -> dict:
    """Write ``outdir/comfort/`` from the solved study in ``outdir``; return comfort.json's content."""
    meta = load_study(outdir)
    cases = case_dirs(outdir, meta)
    frame = meta["frame"]
    res, height, u_ref = float(meta["resolution"]), float(meta["height"]), float(meta["u_ref"])
    first = next(iter(cases))
    grid, zt, inside, roofs = site_grid(os.path.join(first, "constant", "polyMesh"), res)
    shared = meta.get("shape") == "round"
    centres = cell_centres(os.path.join(first, "constant", "polyMesh")) if shared else None
    directions = [cases[c] for c in cases]
    K = []
    for c in cases:
        if progress:
            progress(f"comfort: {os.path.basename(c)}", len(K) / len(cases))
        K.append(speed_ratio(c, grid, zt, inside, height, u_ref, centres))
    K = np.array(K)
    rep = {"grid": {"nx": grid.nx, "ny": grid.ny, "resolution_m": res, "height_m": height,
                    "geotransform": list(grid.geotransform(frame["origin"])), "crs": frame.get("crs"),
                    "epsg": frame.get("epsg")},
           "directions": {}, "outputs": []}
    final = os.path.join(outdir, "comfort")
    with atomic_dir(final) as tmp:
        for k, d in enumerate(directions):
            stem = f"speed_ratio_{case_name(d)}"
            write_float_tif(os.path.join(tmp, stem + ".tif"), K[k], grid, frame, f"speed ratio, wind from {d:g} deg")
            write_ratio_png(os.path.join(tmp, stem + ".png"), K[k], grid, frame, roofs, inside, d)
            v = K[k][np.isfinite(K[k])]
            rep["directions"][case_name(d)] = {"wind_from": d, "K_mean": round(float(v.mean()), 4),
                                               "K_max": round(float(v.max()), 4),
                                               "K_p95": round(float(np.percentile(v, 95)), 4)}
            rep["outputs"] += [stem + ".tif", stem + ".png"]
        if meta.get("climate"):
            climate = read_climate(meta["climate"])
            sec = sector_directions(climate, directions)
            cls, unsafe, _ = comfort_classes(K, climate, sec, criteria)
            write_class_tif(os.path.join(tmp, "comfort.tif"), cls, unsafe, grid, frame, criteria)
            write_class_geojson(os.path.join(tmp, "comfort.geojson"), cls, unsafe, grid, frame, criteria)
            write_class_png(os.path.join(tmp, "comfort.png"), cls, unsafe, grid, frame, roofs, inside, criteria)
            n = max(int((cls > 0).sum()), 1)
            rep["classes"] = {c.name: round(float((cls == c.code).sum()) / n, 4) for c in criteria["classes"]}
            rep["unsafe_fraction"] = round(float(unsafe.sum()) / n, 5)
            rep["climate"] = meta["climate"]
            rep["outputs"] += ["comfort.tif", "comfort.geojson", "comfort.png"]
        rep["outputs"].append("comfort.json")
        with atomic_open(os.path.join(tmp, "comfort.json"), "w") as fh:
            json.dump(rep, fh, indent=1)
    if progress:
        progress("comfort: done", 1.0)
    return rep
