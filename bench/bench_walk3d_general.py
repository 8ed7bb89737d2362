"""The general 3D walk (cityseam.union.walk3d_general) against OCC multiFuse and manifold3d.

Usage:
  .venv/bin/python bench/bench_walk3d_general.py [--n 100] [--seed 1] [--skip-occ]
  .venv/bin/python bench/bench_walk3d_general.py --denhaag [PATH] [--skip-occ]

Sets (random, seeded; all corners snapped to the 1 mm grid):
  tilted:  n boxes 1-3 m, rotated at random in 3D (as their convex hulls: 12 triangles each),
           scattered over a square sized so that each overlaps a few others;
  upright: n boxes rotated about z only (planar quads, vertical walls), same spread;
  hulls:   n convex hulls of 8 random points.
Per set and engine: wall and CPU time (s), the union volume (m^3) and the ratio engine / walk.

--denhaag: a LoD2 city model instead (default the Den Haag tile, ../shared/data/denhaag_lod2/
DenHaag_01.city.json; tests/data/denhaag/denhaag_clip.city.json for the clip): its buildings
loaded and repaired (cityseam.models), grouped into clusters of touching buildings, each cluster
placed and conformed as the pipeline does (cityseam.models.build), then united per cluster by
each engine. Faces that are not planar on the grid are split into triangles first (as the walk
does) for OCC, which cannot build them. Per engine: clusters united, failed, wall and CPU time,
the total volume, and the largest cluster's time.
"""
from __future__ import annotations

import argparse
import os
import sys
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(os.path.dirname(HERE), "lib"))

from cityseam.core.model import Polyhedron  # noqa: E402
from cityseam.core.tolerances import Tolerances  # noqa: E402

TOL = Tolerances()


def snap(v):
    return np.round(np.asarray(v, float) / TOL.precision) * TOL.precision


def hull(points) -> Polyhedron:
    from scipy.spatial import ConvexHull

    P = snap(points)
    h = ConvexHull(P)
    faces = []
    for s, eq in zip(h.simplices, h.equations):
        a, b, c = P[s]
        if np.dot(np.cross(b - a, c - a), eq[:3]) < 0:
            s = s[[0, 2, 1]]
        faces.append([np.asarray(s, np.int64)])
    return Polyhedron(P, faces)


def rotation(rng):
    q = rng.normal(size=4)
    w, x, y, z = q / np.linalg.norm(q)
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


CORNERS = np.array([[i, j, k] for i in (-0.5, 0.5) for j in (-0.5, 0.5) for k in (-0.5, 0.5)])
BOX_FACES = [[0, 2, 3, 1], [4, 5, 7, 6], [0, 1, 5, 4], [2, 6, 7, 3], [0, 4, 6, 2], [1, 3, 7, 5]]


def tilted(n, rng, side):
    out = []
    for _ in range(n):
        size = rng.uniform(1, 3, 3)
        c = np.array([*rng.uniform(0, side, 2), rng.uniform(1.5, 3)])
        out.append(hull(CORNERS * size @ rotation(rng).T + c))
    return out


def upright(n, rng, side):
    out = []
    for _ in range(n):
        size = rng.uniform(1, 3, 3)
        a = rng.uniform(0, np.pi)
        R = np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]])
        c = np.array([*rng.uniform(0, side, 2), 0.0])
        V = snap((CORNERS * size + [0, 0, size[2] / 2]) @ R.T + c)
        faces = []
        for f in BOX_FACES:  # outward: the loop's normal points away from the centre
            q = V[f]
            if np.dot(np.cross(q[1] - q[0], q[2] - q[1]), q.mean(axis=0) - V.mean(axis=0)) < 0:
                f = f[::-1]
            faces.append([np.array(f, np.int64)])
        out.append(Polyhedron(V, faces))
    return out


def hulls(n, rng, side):
    return [hull(rng.uniform(-1.2, 1.2, (8, 3)) + [*rng.uniform(0, side, 2), 2.0]) for _ in range(n)]


def run_walk(polys):
    from cityseam.union.walk3d_general import unite_polyhedra_detail

    return unite_polyhedra_detail(polys, TOL).volume


def run_occ(polys):
    from cityseam.union.solids import polyhedron_to_solid

    solids = [polyhedron_to_solid(p) for p in polys]
    return solids[0].multiFuse(solids[1:], float(TOL.fuzzy)).removeSplitter().Volume


def run_manifold(polys):
    import manifold3d as m3

    ms = [m3.Manifold(m3.Mesh64(vert_properties=np.asarray(p.vertices, np.float64),
                                tri_verts=p.triangles().astype(np.uint64))) for p in polys]
    bad = [k for k, m in enumerate(ms) if m.status() != m3.Error.NoError]
    if bad:  # manifold3d takes an input it cannot read as empty: say so instead of a smaller volume
        raise ValueError(f"manifold3d refuses polyhedron {bad[0]} ({ms[bad[0]].status()}) of {len(ms)}")
    return m3.Manifold.batch_boolean(ms, m3.OpType.Add).volume()


def timed(f, polys):
    t0, c0 = time.perf_counter(), time.process_time()
    try:
        v = f(polys)
    except Exception as exc:  # keep the table
        return None, time.perf_counter() - t0, time.process_time() - c0, f"{type(exc).__name__}: {exc}"
    return v, time.perf_counter() - t0, time.process_time() - c0, ""


def denhaag_clusters(path):
    """Per cluster of touching buildings of the model at path: its placed, conformed polyhedra."""
    from cityseam.core.tolerances import Tolerances as T
    from cityseam.models import load_model
    from cityseam.models.build import _clusters, _placed
    from cityseam.models.conform import conform_parts

    tol = T.from_precision(0.001)
    ms = load_model({"path": path, "lod": "", "crs": "EPSG:7415"}, {"crs": ""}, tol)
    out = []
    for g in _clusters(ms, tol):
        base = min(float(min(p.vertices[gg, 2].min() if len(gg) else p.vertices[:, 2].min()
                             for p, gg in ms.solids[b])) for b in g)
        polys, _ = conform_parts([q for b in g for q in _placed(ms.solids[b], base, tol)], tol)
        out.append(polys)
    return out


def planar_faces(poly: Polyhedron, eps: float = 1e-7) -> Polyhedron:
    """poly with each face further than eps (m) from its plane split into triangles (for OCC)."""
    from cityseam.core.geometry import triangulate_faces

    V = np.asarray(poly.vertices, float)
    faces = []
    for f in poly.faces:
        P = V[np.concatenate(f)]
        c = P.mean(axis=0)
        n = np.linalg.svd(P - c, full_matrices=False)[2][-1]
        if np.abs((P - c) @ n).max() > eps:
            faces += [[t] for t in triangulate_faces(V, [f])]
        else:
            faces.append(f)
    return Polyhedron(V, faces)


def run_walk_model(polys):
    from cityseam.union.walk3d_general import unite_polyhedra_detail

    return unite_polyhedra_detail(polys, TOL, "separate").volume


def run_occ_model(polys):
    if len(polys) == 1:  # multiFuse wants at least one other solid
        from cityseam.union.solids import polyhedron_to_solid

        return polyhedron_to_solid(planar_faces(polys[0])).Volume
    return run_occ([planar_faces(p) for p in polys])


def denhaag(path, skip_occ):
    t0 = time.perf_counter()
    clusters = denhaag_clusters(path)
    sizes = [len(c) for c in clusters]
    print(f"{path}: {len(clusters)} clusters of {sum(sizes)} parts (largest {max(sizes)}), loaded, repaired and "
          f"conformed in {time.perf_counter() - t0:.1f} s")
    engines = [("walk (general)", run_walk_model), ("manifold3d", run_manifold)]
    if not skip_occ:
        from cityseam.core.occ import part

        part()
        engines.append(("OCC multiFuse", run_occ_model))
    big = int(np.argmax(sizes))
    print("| engine | clusters united | failed | wall s | CPU s | volume m^3 | CPU ratio engine / walk | "
          f"largest ({sizes[big]} parts) CPU s | max volume difference from the walk |")
    print("|---|---|---|---|---|---|---|---|---|")
    base, walk_vols, notes = None, None, []
    for ename, f in engines:
        wall, cpu, big_cpu, vols, fails = 0.0, 0.0, 0.0, {}, []
        for k, polys in enumerate(clusters):
            v, w, c, err = timed(f, polys)
            wall, cpu = wall + w, cpu + c
            if k == big:
                big_cpu = c
            if v is None:
                fails.append(f"{sizes[k]} parts: {err[:90]}")
            else:
                vols[k] = v
        base = cpu if base is None else base
        walk_vols = vols if walk_vols is None else walk_vols
        both = [k for k in vols if k in walk_vols]
        diff, worst = max(((abs(vols[k] - walk_vols[k]) / walk_vols[k], k) for k in both), default=(0.0, None))
        if diff > 1e-6:
            notes.append(f"  {ename}: largest volume difference on a cluster of {sizes[worst]} parts: "
                         f"{vols[worst]:.3f} m^3, the walk {walk_vols[worst]:.3f} m^3")
        print(f"| {ename} | {len(vols)} | {len(fails)} | {wall:.2f} | {cpu:.2f} | {sum(vols.values()):.1f} | "
              f"{cpu / base:.3g} | {big_cpu:.2f} | {diff:.2e} (relative, {len(both)} clusters) |")
        notes += [f"  {ename} failed on {x}" for x in fails]
    print("\n".join(notes))


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--n", type=int, default=100)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--skip-occ", action="store_true")
    ap.add_argument("--denhaag", nargs="?", const=os.path.join(os.path.dirname(HERE), "..", "shared", "data",
                                                               "denhaag_lod2", "DenHaag_01.city.json"))
    a = ap.parse_args(argv)
    if a.denhaag:
        return denhaag(os.path.normpath(a.denhaag), a.skip_occ)
    side = 2.0 * np.sqrt(a.n)  # about 3-4 neighbours per box
    engines = [("walk (general)", run_walk), ("manifold3d", run_manifold)]
    if not a.skip_occ:
        from cityseam.core.occ import part

        part()
        engines.append(("OCC multiFuse", run_occ))
    print(f"| set ({a.n} solids) | engine | wall s | CPU s | volume m^3 | CPU ratio engine / walk |")
    print("|---|---|---|---|---|---|")
    for name, make in (("tilted boxes", tilted), ("upright boxes", upright), ("convex hulls", hulls)):
        polys = make(a.n, np.random.default_rng(a.seed), side)
        base = None
        for ename, f in engines:
            v, wall, cpu, err = timed(f, polys)
            if base is None:
                base = cpu
            vol = f"{v:.6f}" if v is not None else err[:60]
            print(f"| {name} | {ename} | {wall:.3f} | {cpu:.3f} | {vol} | {cpu / base:.3g} |")


if __name__ == "__main__":
    main()
