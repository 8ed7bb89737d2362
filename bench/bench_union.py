"""Ingest + extrude + cluster + union (OCC engine) on OKC, OKC tiled 8 x 8, and Boston.

Usage:
  .venv/bin/python bench/bench_union.py [--boston PATH] [--tiles N] [--no-boston] [--no-peer]

Per stage: wall time (s), CPU time of this process (s) and peak resident memory (MiB, the stage's own high-water mark: the
kernel's peak-RSS counter is reset before each stage through /proc/self/clear_refs, so it starts
from what the earlier stages left resident: Python and OCC keep freed memory).
Stages:
  ingest   read, reproject, validate, repair (cityseam.footprints.load.load_footprints; a plain
           pyshp/GDAL reader stands in while that module is missing -- the table says which)
  extrude  every footprint to its prism, as arrays (solids.prism) and as a Part.Solid (prism_solid)
  cluster  STRtree clustering of touching prisms (union.cluster.cluster_footprints)
  union    cityseam.union.runner.unite(engine="occ") over all clusters (builds its own solids)
  peer     the reference: one plain OCC multiFuse of all prisms (fuzzy = tol.fuzzy), no clustering
The last column is union / peer in CPU time. Heavy: the tiled peer multiFuse takes about a minute.
"""
from __future__ import annotations

import argparse
import os
import sys
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
sys.path.insert(0, os.path.join(ROOT, "lib"))

from cityseam.core.model import Footprint  # noqa: E402
from cityseam.core.tolerances import Tolerances  # noqa: E402

OKC_TOML = os.path.join(ROOT, "samples", "okc", "okc.toml")
OKC_SHP = os.path.join(ROOT, "samples", "okc", "OKCSmallDomainJU2003.shp")
BOSTON = os.path.join(ROOT, "tests", "data", "boston", "boston_buildings_utm19n.gpkg")
BOSTON_SHARED = "/work/shared/data/boston/boston_buildings_utm19n.gpkg"


# ---- measurement --------------------------------------------------------------------------------

def _reset_peak() -> bool:
    try:
        with open("/proc/self/clear_refs", "w") as fh:
            fh.write("5")
        return True
    except OSError:
        return False


def _peak_mib() -> float:
    with open("/proc/self/status") as fh:
        for line in fh:
            if line.startswith("VmHWM:"):
                return int(line.split()[1]) / 1024.0
    import resource
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def measure(func, *args):
    """(result, (wall seconds, CPU seconds of this process), peak RSS MiB during the call)."""
    _reset_peak()
    t0, c0 = time.perf_counter(), time.process_time()
    out = func(*args)
    return out, (time.perf_counter() - t0, time.process_time() - c0), _peak_mib()


# ---- ingest -------------------------------------------------------------------------------------

def ingest_cityseam(cfg_raw: dict, base_dir: str, tol: Tolerances):
    from cityseam import config
    from cityseam.footprints.load import load_footprints

    cfg = config.from_dict(cfg_raw, source="bench", base_dir=base_dir)
    fset = load_footprints(cfg["footprints"], cfg["project"], tol)
    return fset.footprints


def _orient(poly, tol):
    """shapely Polygon -> (shell CCW, holes CW) snapped open rings in the local frame."""
    import shapely
    poly = shapely.geometry.polygon.orient(poly, 1.0)
    shell = tol.snap(np.asarray(poly.exterior.coords)[:-1, :2])
    holes = [tol.snap(np.asarray(r.coords)[:-1, :2]) for r in poly.interiors]
    return shell, holes


def ingest_plain_shp(path: str, tol: Tolerances, height_field: str):
    """Stand-in reader (pyshp): origin = floor of the bbox minimum, snap, orient; valid polygons only."""
    import shapefile
    import shapely
    r = shapefile.Reader(path)
    names = [f[0] for f in r.fields[1:]]
    origin = np.floor(np.array(r.bbox[:2]))
    out = []
    for i, sr in enumerate(r.iterShapeRecords()):
        geom = shapely.geometry.shape(sr.shape.__geo_interface__)
        geom = shapely.affinity.translate(geom, -origin[0], -origin[1])
        top = float(sr.record[names.index(height_field)])
        for k, poly in enumerate(getattr(geom, "geoms", [geom])):
            shell, holes = _orient(poly, tol)
            out.append(Footprint(str(i), str(i), shell, holes, 0.0, top, part=k))
    return out


def ingest_plain_ogr(path: str, tol: Tolerances, floors_field: str, floor_height: float):
    """Stand-in reader (GDAL): make_valid, polygon parts above 1 m^2, height = floors x floor_height
    (1 floor when unknown)."""
    import shapely
    from osgeo import ogr
    ds = ogr.Open(path)
    layer = ds.GetLayer(0)
    x0, _, y0, _ = layer.GetExtent()
    origin = np.floor(np.array([x0, y0]))
    out = []
    for feat in layer:
        g = feat.GetGeometryRef()
        if g is None:
            continue
        geom = shapely.from_wkb(bytes(g.ExportToWkb()))
        geom = shapely.affinity.translate(geom, -origin[0], -origin[1])
        geom = shapely.set_precision(shapely.make_valid(geom), tol.precision)
        floors = feat.GetField(floors_field) or 0
        top = floor_height * max(int(floors), 1)
        parts = [p for p in shapely.get_parts(geom) if p.geom_type == "Polygon" and p.area >= 1.0]
        fid = str(feat.GetFID())
        for k, poly in enumerate(parts):
            shell, holes = _orient(poly, tol)
            out.append(Footprint(fid, fid, shell, holes, 0.0, top, part=k))
    return out


def ingest(site: str, path: str, tol: Tolerances):
    """(footprints, which reader)."""
    try:
        import cityseam.footprints.load  # noqa: F401
        have = True
    except ImportError:
        have = False
    if site == "okc":
        if have:
            return ingest_cityseam({"footprints": {"path": path, "height_field": "AVGHT_M"}}, ROOT, tol), "cityseam"
        return ingest_plain_shp(path, tol, "AVGHT_M"), "plain pyshp"
    if have:
        return ingest_cityseam({"footprints": {"path": path, "floors_field": "stories", "floor_height": 3.0,
                                               "default_height": 3.0}}, ROOT, tol), "cityseam"
    return ingest_plain_ogr(path, tol, "stories", 3.0), "plain GDAL"


def tile(fps: list[Footprint], n: int) -> list[Footprint]:
    """``fps`` repeated on an n x n grid (spacing: the extent plus 100 m)."""
    pts = np.concatenate([f.shell for f in fps])
    span = pts.max(axis=0) - pts.min(axis=0) + 100.0
    out = []
    for i in range(n):
        for j in range(n):
            d = np.array([i * span[0], j * span[1]])
            for f in fps:
                out.append(Footprint(f"{f.fid}@{i},{j}", f"{f.building_id}@{i},{j}", f.shell + d,
                                     [h + d for h in f.holes], f.base, f.top, f.part))
    return out


# ---- stages -------------------------------------------------------------------------------------

def extrude(fps):
    """Prisms as arrays and as solids; footprints OCC refuses are counted, not fatal."""
    from cityseam.core.model import CitySeamError
    from cityseam.union.solids import prism, prism_solid
    polys, solids, refused = [], [], 0
    for f in fps:
        polys.append(prism(f))
        try:
            solids.append(prism_solid(f))
        except CitySeamError:
            refused += 1
    return polys, solids, refused


def peer_multifuse(solids, tol):
    fused = solids[0].multiFuse(solids[1:], tol.fuzzy)
    return fused


def run_site(label, fps, tol, reader, t_ingest, m_ingest, peer: bool):
    from cityseam.union.cluster import cluster_footprints
    from cityseam.union.runner import unite

    (polys, solids, refused), t_ex, m_ex = measure(extrude, fps)
    clusters, t_cl, m_cl = measure(cluster_footprints, fps, tol)
    (buildings, rep), t_un, m_un = measure(unite, clusters, "occ", tol, {})
    sizes = np.array([len(c.footprints) for c in clusters])
    info = (f"{len(fps)} prisms, {len(clusters)} clusters (largest {sizes.max()}, {int((sizes > 1).sum())} with >1), "
            f"{rep['count']} buildings, failed {len(rep['failed_clusters'])}, V = {rep['volume_m3']:.1f} m^3"
            + (f", {refused} prisms refused by OCC" if refused else ""))
    t_peer = m_peer = None
    if peer:
        fused, t_peer, m_peer = measure(peer_multifuse, solids, tol)
        info += f"; peer V = {fused.Volume:.1f} m^3 ({len(fused.Solids)} solids)"
        del fused
    row(label, "ingest" + (f" ({reader})" if reader else ""), t_ingest, m_ingest, None)
    row(label, "extrude", t_ex, m_ex, None)
    row(label, "cluster", t_cl, m_cl, None)
    row(label, "union (occ engine)", t_un, m_un, (t_un[1] / t_peer[1]) if t_peer else None)
    if peer:
        row(label, "peer: plain multiFuse", t_peer, m_peer, 1.0)
    return info, rep


def row(label, stage, t, m, ratio):
    r = f"{ratio:7.3f}" if ratio is not None else ""
    print(f"{label:<12} {stage:<28} {t[0]:9.3f} {t[1]:9.3f} {m:9.0f} {r:>7}", flush=True)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--boston", default=None, help="Boston footprints (GPKG); default tests/data/boston/...")
    ap.add_argument("--no-boston", action="store_true", help="skip Boston")
    ap.add_argument("--tiles", type=int, default=8, help="OKC repeated on N x N tiles (0: skip)")
    ap.add_argument("--no-peer", action="store_true", help="skip the plain multiFuse reference runs")
    ap.add_argument("--boston-peer", action="store_true", help="also run the plain multiFuse on Boston (slow)")
    args = ap.parse_args(argv)

    from cityseam.core.occ import part
    part()
    tol = Tolerances.from_precision(0.001)
    infos = []
    print(f"{'set':<12} {'stage':<28} {'wall s':>9} {'cpu s':>9} {'peak MiB':>9} {'ratio':>7}")
    print("-" * 79, flush=True)

    (okc, reader), t, m = measure(ingest, "okc", OKC_SHP, tol)
    infos.append(("OKC", run_site("OKC", okc, tol, reader, t, m, not args.no_peer)[0]))
    if args.tiles > 0:
        tiled, t, m = measure(tile, okc, args.tiles)
        infos.append((f"OKC {args.tiles}x{args.tiles}",
                      run_site(f"OKC {args.tiles}x{args.tiles}", tiled, tol, "tiling", t, m, not args.no_peer)[0]))
        del tiled
    if not args.no_boston:
        path = args.boston or (BOSTON if os.path.exists(BOSTON) else BOSTON_SHARED)
        (boston, reader), t, m = measure(ingest, "boston", path, tol)
        infos.append(("Boston", run_site("Boston", boston, tol, reader, t, m, args.boston_peer)[0]))

    print()
    for label, info in infos:
        print(f"{label}: {info}")
    print("ratio = CPU time / CPU time of the plain multiFuse of the same prisms, in this run "
          "(CPU time, because the machine may be shared; wall time is the user's wait)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
