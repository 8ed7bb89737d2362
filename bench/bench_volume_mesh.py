"""Volume-mesh benchmark on the OKC domain, per engine (Netgen, Gmsh HXT): time and peak memory against tets.

The real OKC pipeline (155 JU2003 footprints, OCC union, the constructed 10 m terrain eased into
the flat ring, surface.build_surface, close_domain; COST 732 domain for wind from the south) at a
few surface resolutions, each meshed through ``volume_mesh.mesh_volume`` (the engine in its child
process). Every case runs in a fresh Python process of this script, so that the peak memory is
that case's mesher child alone (RUSAGE_CHILDREN of that process) and the CPU time is its own.

Usage: .venv/bin/python bench/bench_volume_mesh.py [--quick] [--netgen-all] [--large | --large-only]
  --quick       the ~100k rows only
  --netgen-all  also the earlier Netgen settings (0 and 3 optimisation steps)
  --large       also Gmsh on the near_edge 2 surface (1.7M tets and more)
  --large-only  only those (no ratios: they have no Netgen row)
Prints a Markdown table and the gmsh/netgen ratios at equal settings (copied into bench/README.md).
"""
import json
import os
import resource
import subprocess
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
sys.path.insert(0, os.path.join(os.path.dirname(HERE), "lib"))

# surfaces: near_edge, max_edge, max_size of the closed boundary (okc_domain.okc_closed)
SURFACES = {"8": (8.0, 100.0, 120.0), "4": (4.0, 60.0, 60.0), "3": (3.0, 60.0, 60.0), "2": (2.0, 50.0, 60.0)}
# (label, surface, engine, building_size, terrain_size, max_size, optimize_steps (Netgen), threads, extra [mesh])
CASES = [
    ("~100k", "8", "netgen", 8.0, 20.0, 120.0, 1, 1, {}),
    ("~100k", "8", "gmsh", 8.0, 20.0, 120.0, 0, 1, {}),
    ("~1M", "4", "netgen", 4.0, 10.0, 60.0, 1, 1, {}),
    ("~1M", "4", "gmsh", 4.0, 10.0, 60.0, 0, 1, {}),
    ("~1M", "4", "gmsh", 4.0, 10.0, 60.0, 0, 1, {"gmsh_relocate": False}),
    ("~1M", "4", "gmsh", 4.0, 10.0, 60.0, 0, 2, {}),
    ("~1M", "3", "netgen", 3.0, 10.0, 60.0, 1, 1, {}),
    ("~1M", "3", "gmsh", 3.0, 10.0, 60.0, 0, 1, {}),
]
NETGEN_ALL = [
    ("~100k", "8", "netgen", 8.0, 20.0, 120.0, 3, 1, {}),
    ("~1M", "4", "netgen", 4.0, 10.0, 60.0, 0, 1, {}),
]
LARGE = [
    ("large", "2", "gmsh", 2.0, 6.0, 40.0, 0, 1, {}),
    ("large", "2", "gmsh", 1.5, 4.0, 30.0, 0, 1, {}),
]


def run_case(case) -> dict:
    """Mesh one case in this process (called in the per-case subprocess); the measured row."""
    from okc_domain import okc_closed

    from cityseam.volume.mesh import mesh_volume

    label, surf, engine, bs, ts, ms, opt, threads, extra = case
    near, mx, surf_max = SURFACES[surf]
    closed, _, _ = okc_closed(near_edge=near, max_edge=mx, max_size=surf_max)
    cfg = {"engine": engine, "building_size": bs, "terrain_size": ts, "max_size": ms, "grading": 0.3,
           "boundary_layers": 0, "first_layer": 0.2, "optimize_steps": opt, "threads": threads, **extra}
    r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    t = time.perf_counter()
    vm = mesh_volume(closed, cfg)
    wall = time.perf_counter() - t
    r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    rep = vm.report()
    q = rep["quality"]
    cpu = (r1.ru_utime + r1.ru_stime) - (r0.ru_utime + r0.ru_stime)
    return {"label": label, "surface": surf, "engine": engine, "sizes": f"{near:g} / {bs:g} / {ts:g} / {ms:g}",
            "opt": opt if engine == "netgen" else ("no Relocate3D" if extra.get("gmsh_relocate") is False else "-"),
            "threads": threads, "triangles": int(len(closed.faces)),
            "tets": rep["tetrahedra"], "wall": wall, "cpu": cpu, "peak_mb": r1.ru_maxrss / 1024.0,
            "min_dih": q["min_dihedral_deg"], "mean_dih": q["mean_dihedral_deg"],
            "below10": q["histogram"]["0-5"] + q["histogram"]["5-10"],
            "repaired": rep["mesher"].get("repaired"), "seconds": rep["mesher"].get("seconds", {}),
            "load": os.getloadavg()[0]}


def main(argv):
    if len(argv) == 2 and argv[0] == "--case":
        print("ROW " + json.dumps(run_case(json.loads(argv[1]))), flush=True)
        return 0
    cases = list(CASES)
    if "--netgen-all" in argv:
        cases += NETGEN_ALL
    if "--large" in argv:
        cases += LARGE
    if "--quick" in argv:
        cases = [c for c in cases if c[0] == "~100k"]
    if "--large-only" in argv:
        cases = list(LARGE)
    rows = []
    for case in cases:
        proc = subprocess.run([sys.executable, os.path.abspath(__file__), "--case", json.dumps(case)],
                              capture_output=True, text=True)
        row = next((json.loads(ln[4:]) for ln in proc.stdout.splitlines() if ln.startswith("ROW ")), None)
        if row is None:
            print(f"failed {case}: {proc.stderr[-2000:]}", file=sys.stderr, flush=True)
            continue
        rows.append(row)
        print(f"done {row['label']} {row['engine']} x{row['threads']}: {row['tets']} tets in {row['wall']:.1f} s "
              f"(CPU {row['cpu']:.1f} s, load {row['load']:.1f}) {row['seconds']}", file=sys.stderr, flush=True)
    print(f"{os.cpu_count()} cores shared with other jobs; load average at the end: {os.getloadavg()[0]:.1f} "
          "(wall times include waiting for a core; child CPU is the fair figure)")
    print()
    print("| target | engine | threads | near_edge / building / terrain / max size (m) | boundary triangles | tetrahedra "
          "| Netgen optimise steps / Gmsh | wall (s) | child CPU (s) | tets per CPU s | peak child RSS (MB) "
          "| min dihedral (deg) | mean dihedral (deg) | tets < 10 deg | Gmsh: < 10 deg before the repair |")
    print("|---|---|---:|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    for r in rows:
        print(f"| {r['label']} | {r['engine']} | {r['threads']} | {r['sizes']} | {r['triangles']} | {r['tets']} "
              f"| {r['opt']} | {r['wall']:.1f} | {r['cpu']:.1f} | {r['tets'] / r['cpu']:.0f} | {r['peak_mb']:.0f} "
              f"| {r['min_dih']:.1f} | {r['mean_dih']:.1f} | {r['below10']} "
              f"| {r['repaired']['found'] if r['repaired'] else '-'} |")
    print()
    print("Ratios gmsh / netgen at the same surface and sizes (Netgen with 1 optimisation step, 1 thread):")
    print()
    print("| target | gmsh threads | tetrahedra | wall | child CPU | tets per CPU s | peak RSS | min dihedral |")
    print("|---|---:|---:|---:|---:|---:|---:|---:|")
    for g in rows:
        if g["engine"] != "gmsh":
            continue
        n = next((r for r in rows if r["engine"] == "netgen" and r["opt"] == 1 and r["sizes"] == g["sizes"]), None)
        if n is None:
            continue
        dih = f"{g['min_dih'] / n['min_dih']:.2f}" if n["min_dih"] >= 0.05 else f"{g['min_dih']:.1f} vs {n['min_dih']:.1f} deg"
        print(f"| {g['label']}{' ' + g['opt'] if g['opt'] != '-' else ''} | {g['threads']} | {g['tets'] / n['tets']:.2f} "
              f"| {g['wall'] / n['wall']:.3f} | {g['cpu'] / n['cpu']:.3f} "
              f"| {(g['tets'] / g['cpu']) / (n['tets'] / n['cpu']):.1f} | {g['peak_mb'] / n['peak_mb']:.2f} | {dih} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
