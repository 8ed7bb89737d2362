"""Fingerprints of the sample surfaces, to show that a refactoring changes no geometry.

Runs the footprints, buildings, domain and surface stages of each site and prints the SHA-256 of
the surface's vertices (float64 bytes), triangles (int64 bytes) and patch ids, with the counts and
the Qt mean. Run it before and after a change that should not change behaviour and compare:

    .venv/bin/python bench/surface_hashes.py --sites okc,capetown,boston > before.txt

okc and capetown use their sample configs (samples/*/*.toml); boston uses the flat-ground settings
of bench_surface.py on the shared Boston footprints, when they are on this machine.
"""
from __future__ import annotations

import argparse
import hashlib
import os
import sys

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
sys.path.insert(0, os.path.join(ROOT, "lib"))
sys.path.insert(0, HERE)


def _digest(a: np.ndarray, dtype) -> str:
    return hashlib.sha256(np.ascontiguousarray(a, dtype=dtype).tobytes()).hexdigest()[:16]


def _config(name: str):
    from cityseam import config

    if name in ("okc", "capetown"):
        return config.load(os.path.join(ROOT, "samples", name, f"{name}.toml"))
    from bench_surface import site_configs

    sites = site_configs([])
    if name not in sites:
        return None
    raw, base = sites[name]
    raw = {k: dict(v) for k, v in raw.items()}
    raw["domain"] = {"enabled": False}
    return config.from_dict(raw, source=name, base_dir=base)


def site_hashes(name: str) -> dict | None:
    from cityseam import pipeline

    cfg = _config(name)
    if cfg is None:
        return None
    tol = pipeline.tolerances(cfg)
    fs = pipeline.stage_footprints(cfg, tol)
    buildings, _ = pipeline.stage_buildings(cfg, fs, tol)
    spec = pipeline.stage_domain(cfg, buildings)
    _, surface, rep = pipeline.stage_surface(cfg, fs, buildings, spec, tol)
    return {"site": name, "vertices": len(surface.vertices), "triangles": len(surface.faces),
            "v": _digest(surface.vertices, np.float64), "f": _digest(surface.faces, np.int64),
            "patch": _digest(surface.patch, np.int64), "qt_mean": rep.get("qt", {}).get("mean")}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sites", default="okc,capetown")
    args = ap.parse_args(argv)
    for name in args.sites.split(","):
        h = site_hashes(name)
        if h is None:
            print(f"{name}: no data here, skipped")
            continue
        print(" ".join(f"{k}={v}" for k, v in h.items()), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
