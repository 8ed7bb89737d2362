"""Run every benchmark in bench/ (bench_*.py) one after the other and keep their tables.

Usage: .venv/bin/python bench/run_all.py [NAME ...]   (e.g. `union walk` runs bench_union.py and bench_walk.py)
Each script prints its own table; the combined output is also written to bench/results/latest.txt.
"""
import glob
import os
import subprocess
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))


def main(argv):
    scripts = sorted(glob.glob(os.path.join(HERE, "bench_*.py")))
    if argv:
        scripts = [s for s in scripts if any(os.path.basename(s) == f"bench_{a}.py" for a in argv)]
    os.makedirs(os.path.join(HERE, "results"), exist_ok=True)
    lines = []
    failed = 0
    for script in scripts:
        t0 = time.perf_counter()
        proc = subprocess.run([sys.executable, script], capture_output=True, text=True)
        head = f"== {os.path.basename(script)} ({time.perf_counter() - t0:.1f} s, exit {proc.returncode})"
        print(head, flush=True)
        print(proc.stdout, flush=True)
        if proc.returncode:
            failed += 1
            print(proc.stderr[-4000:], flush=True)
        lines += [head, proc.stdout, proc.stderr[-4000:] if proc.returncode else ""]
    with open(os.path.join(HERE, "results", "latest.txt"), "w") as fh:
        fh.write("\n".join(lines))
    return 1 if failed else 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
