"""Build (and cache) the closed OKC CFD domain for the volume-mesh benchmark.

footprints -> buildings (walk engine) -> size_domain (COST 732, wind from the south) -> the
constructed OKC terrain eased into a flat ring -> surface.build_surface -> close_domain.
The closed surface is cached as an .npz beside the results (bench/results/), keyed by the settings.
"""
import hashlib
import json
import os
import sys
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
sys.path.insert(0, os.path.join(ROOT, "lib"))

from cityseam import config as config_mod  # noqa: E402
from cityseam.core.model import Surface  # noqa: E402

OKC = os.path.join(ROOT, "samples", "okc")


def okc_closed(near_edge=2.0, max_edge=50.0, max_size=60.0, terrain=True, engine="occ", cache=True,
               clip=None, progress=None):
    """(closed Surface, DomainSpec report dict, seconds per stage) of the OKC domain.

    clip: optional [xmin, ymin, xmax, ymax] (EPSG:26914) keeping part of downtown (smaller meshes).
    """
    raw = {
        "project": {"name": "okc"},
        "footprints": {"path": os.path.join(OKC, "OKCSmallDomainJU2003.shp"), "height_field": "AVGHT_M",
                       "clip": list(clip or [])},
        "buildings": {"engine": engine},
        "terrain": {"dem": os.path.join(OKC, "okc_terrain.asc") if terrain else "", "near_edge": near_edge,
                    "max_edge": max_edge},
        "domain": {"guideline": "cost732", "wind_from": 180.0},
        "mesh": {"max_size": max_size},
    }
    key = hashlib.sha1(json.dumps(raw, sort_keys=True).encode()).hexdigest()[:12]
    path = os.path.join(HERE, "results", f"okc_closed_{key}.npz")
    if cache and os.path.exists(path):
        with np.load(path, allow_pickle=False) as z:
            names = json.loads(bytes(z["names"]).decode())
            info = json.loads(bytes(z["info"]).decode())
            return Surface(z["vertices"], z["faces"], z["patch"], names), info["spec"], info["seconds"]
    from cityseam import pipeline
    from cityseam.domain import close_domain, ease_ground, size_domain
    from cityseam.surface import build_surface
    from cityseam.ingest.dem import load_ground

    cfg = config_mod.from_dict(raw, source="okc-bench", base_dir=OKC)
    tol = pipeline.tolerances(cfg)
    sec = {}
    t = time.perf_counter()
    fset = pipeline.stage_footprints(cfg, tol)
    from cityseam.union.cluster import cluster_footprints
    from cityseam.union.runner import unite

    buildings, _ = unite(cluster_footprints(fset.footprints, tol), cfg["buildings"]["engine"], tol,
                         {"non_manifold": cfg["buildings"]["non_manifold"]})
    sec["buildings"] = time.perf_counter() - t
    spec = size_domain(buildings, cfg["domain"])
    lo, hi = spec.boundary.min(axis=0), spec.boundary.max(axis=0)
    t = time.perf_counter()
    ground = load_ground(cfg["terrain"], fset.frame, (lo[0], lo[1], hi[0], hi[1]), tol)
    eased = ease_ground(ground, spec)
    surface, _ = build_surface(buildings, eased, spec.boundary, cfg["terrain"], cfg["footprints"], tol)
    sec["surface"] = time.perf_counter() - t
    t = time.perf_counter()
    closed = close_domain(surface, spec, cfg["domain"], max_size=max_size, grading=cfg["mesh"]["grading"], tol=tol)
    sec["close"] = time.perf_counter() - t
    os.makedirs(os.path.dirname(path), exist_ok=True)
    np.savez(path, vertices=closed.vertices, faces=closed.faces, patch=closed.patch,
             names=np.frombuffer(json.dumps(closed.patch_names).encode(), np.uint8),
             info=np.frombuffer(json.dumps({"spec": spec.report(), "seconds": sec}).encode(), np.uint8))
    return closed, spec.report(), sec


if __name__ == "__main__":
    c, rep, sec = okc_closed(cache=False)
    print(len(c.faces), "triangles", {n: int((c.patch == i).sum()) for i, n in enumerate(c.patch_names)})
    print(json.dumps(rep, indent=1))
    print(sec)
