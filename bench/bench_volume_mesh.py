"""Volume-mesh benchmark on the OKC domain: time and peak memory against tetrahedron count.

The real OKC pipeline (155 JU2003 footprints, OCC union, the constructed 10 m terrain eased into
the flat ring, stitch.build_surface, close_domain; COST 732 domain for wind from the south) at a
few surface resolutions, each meshed by Netgen in its child process with a few optimisation
settings. Peak memory is the child's maximum resident set (Netgen side).

Usage: .venv/bin/python bench/bench_volume_mesh.py [--quick]    (--quick: the ~100k rows only)
Prints a Markdown table (copied into bench/README.md).
"""
import os
import resource
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
sys.path.insert(0, os.path.join(os.path.dirname(HERE), "lib"))

from okc_domain import okc_closed  # noqa: E402

from cityseam.volume_mesh import mesh_volume  # noqa: E402

# (label, near_edge, max_edge, building_size, terrain_size, max_size, optimize_steps)
CASES = [
    ("~100k", 8.0, 100.0, 8.0, 20.0, 120.0, 1),
    ("~100k", 8.0, 100.0, 8.0, 20.0, 120.0, 3),
    ("~1M", 4.0, 60.0, 4.0, 10.0, 60.0, 0),
    ("~1M", 4.0, 60.0, 4.0, 10.0, 60.0, 1),
]


def child_usage() -> tuple[float, float]:
    """(CPU seconds of all finished children, their peak resident set in MB)."""
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime, r.ru_maxrss / 1024.0


def main(argv):
    cases = [c for c in CASES if c[0] == "~100k"] if "--quick" in argv else CASES
    rows = []
    for label, near, mx, bs, ts, ms, opt in cases:
        closed, spec, sec = okc_closed(near_edge=near, max_edge=mx, max_size=ms)
        cfg = {"engine": "netgen", "building_size": bs, "terrain_size": ts, "max_size": ms, "grading": 0.3,
               "boundary_layers": 0, "first_layer": 0.2, "optimize_steps": opt, "threads": 1}
        cpu0, _ = child_usage()
        t = time.perf_counter()
        vm = mesh_volume(closed, cfg)
        wall = time.perf_counter() - t
        cpu1, peak = child_usage()
        rep = vm.report()
        q = rep["quality"]
        rows.append((label, len(closed.faces), rep["tetrahedra"], opt, wall, cpu1 - cpu0,
                     rep["tetrahedra"] / (cpu1 - cpu0), peak, q["min_dihedral_deg"], q["mean_dihedral_deg"],
                     sum(v for k, v in q["histogram"].items() if float(k.split("-")[0]) < 10)))
        print(f"done {label} opt={opt}: {rep['tetrahedra']} tets in {wall:.1f} s", file=sys.stderr, flush=True)
    print(f"load average at the end: {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores (wall times include waiting)")
    print()
    print("| target | boundary triangles | tetrahedra | optimise steps | wall (s) | child CPU (s) | tets per CPU s "
          "| peak child RSS (MB) | min dihedral (deg) | mean dihedral (deg) | tets < 10 deg |")
    print("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    for r in rows:
        print(f"| {r[0]} | {r[1]} | {r[2]} | {r[3]} | {r[4]:.1f} | {r[5]:.1f} | {r[6]:.0f} | {r[7]:.0f} | {r[8]:.1f} "
              f"| {r[9]:.1f} | {r[10]} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
