"""The command line: ``cityseam run CONFIG.toml [--out DIR]``, ``cityseam check CONFIG.toml``, and for a
wind study ``cityseam solve DIR [--jobs K]`` and ``cityseam comfort DIR`` (:mod:`cityseam.study`);
``cityseam validate aij --case A`` scores a case against the AIJ wind-tunnel benchmark (:mod:`cityseam.validate`).

Exit codes: 0 success, 1 bad input or configuration (with the messages; argparse usage errors too),
2 internal error, 130 interrupted by Ctrl-C (SIGINT), 143 stopped by SIGTERM, 141 standard output
closed early (``cityseam run ... | head -1``: the reader went away, as a process killed by SIGPIPE
reports it; nothing more is printed). SIGTERM takes the Ctrl-C path: the child job is killed, the
temporary folders are removed and report.json is written (status "failed", error "Terminated: ...").
"""
from __future__ import annotations

import argparse
import os
import signal
import sys
import threading
import traceback

from cityseam.core.model import Cancelled, CitySeamError

from . import __version__

EXIT_OK, EXIT_INPUT, EXIT_INTERNAL = 0, 1, 2
EXIT_SIGINT, EXIT_SIGPIPE, EXIT_SIGTERM = 128 + signal.SIGINT, 128 + signal.SIGPIPE, 128 + signal.SIGTERM


class Terminated(KeyboardInterrupt):
    """SIGTERM turned into an exception in the main thread, so that it unwinds like Ctrl-C does."""


def _on_sigterm(signum, frame) -> None:
    # one clean stop: a second SIGTERM must not cut the cleanup short (SIGKILL still ends the process)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    raise Terminated("stopped by SIGTERM")


class _Parser(argparse.ArgumentParser):
    """argparse with usage errors as bad input (exit 1): exit 2 means an internal error here."""

    def error(self, message: str):
        self.print_usage(sys.stderr)
        self.exit(EXIT_INPUT, f"{self.prog}: error: {message}\n")


def _quiet_streams() -> None:
    """After a BrokenPipeError: point stdout and stderr at /dev/null so that nothing more (not even
    the interpreter's flush at exit) writes into the closed pipe (the recipe of Python's signal docs)."""
    devnull = os.open(os.devnull, os.O_WRONLY)
    for stream in (sys.stdout, sys.stderr):
        try:
            os.dup2(devnull, stream.fileno())
        except (OSError, ValueError, AttributeError):
            pass
    os.close(devnull)


class ProgressPrinter:
    """The progress callback of the CLI: a tqdm bar per stage on a terminal, plain lines otherwise."""

    def __init__(self, stream=None, tty: bool | None = None):
        self.stream = stream or sys.stderr
        self.tty = self.stream.isatty() if tty is None else tty
        self.stage = None
        self.bar = None
        self.last_decile = -1

    def __call__(self, message: str, fraction: float) -> None:
        stage, _, detail = message.partition(":")
        detail = detail.strip()
        if stage != self.stage:
            self.close()
            self.stage = stage
            self.last_decile = -1
            if self.tty:
                from tqdm import tqdm

                self.bar = tqdm(total=100, desc=f"{stage:<12}", file=self.stream, leave=True,
                                bar_format="{desc} {bar} {percentage:3.0f}% {elapsed} {postfix}")
        fraction = min(max(float(fraction), 0.0), 1.0)
        if self.bar is not None:
            self.bar.n = int(round(100 * fraction))
            if detail and detail not in ("start", "done"):
                self.bar.set_postfix_str(detail[:40], refresh=False)
            self.bar.refresh()
        else:
            decile = int(fraction * 10)
            if decile > self.last_decile:
                self.last_decile = decile
                print(f"[{stage}] {100 * fraction:3.0f}% {detail}".rstrip(), file=self.stream, flush=True)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
            self.bar = None


def _print_accounting(summary: dict, out) -> None:
    print(f"footprints: {summary['input']} in, {summary['used']} used, {summary['repaired']} repaired, "
          f"{summary['rejected']} rejected", file=out)
    by_reason = summary.get("by_reason") or {}
    for reason, count in sorted(by_reason.items(), key=lambda kv: -kv[1])[:12]:
        print(f"  {count:6d}  {reason}", file=out)


def _mesh_cells(m: dict) -> str:
    """'389758 tetrahedra', or for a snappyHexMesh or polyhedral mesh its cells and their kinds."""
    if m.get("tetrahedra") is not None and m.get("engine") != "snappy":
        return f"{m['tetrahedra']} tetrahedra"
    kinds = {k: v for k, v in (m.get("cell_types") or {}).items() if v}
    top = ", ".join(f"{v} {k}" for k, v in sorted(kinds.items(), key=lambda kv: -kv[1])[:3])
    return f"{m.get('cells')} cells ({top})" if top else f"{m.get('cells')} cells"


def _print_run_summary(result, out) -> None:
    rep = result.report
    _print_accounting(rep["footprints"], out)
    b = rep.get("buildings", {})
    if b:
        print(f"buildings:  {b.get('count')} from {b.get('clusters')} clusters, engine {b.get('engine')}, "
              f"volume {b.get('volume_m3', 0):,.0f} m3, failed clusters: {len(b.get('failed_clusters', []))}", file=out)
    s = rep.get("surface", {})
    if s:
        qt = s.get("qt", {})
        print(f"surface:    {s.get('triangles')} triangles, {s.get('boundary_loops')} boundary loop(s), "
              f"Qt mean {qt.get('mean', 0):.3f} min {qt.get('min', 0):.3f}", file=out)
    m = rep.get("mesh", {})
    if m:
        print(f"mesh:       {_mesh_cells(m)}, patches {', '.join(m.get('patches', {}))}", file=out)
    t = rep.get("timings_s", {})
    print("timings:    " + ", ".join(f"{k} {v:.2f}s" for k, v in t.items() if k not in ("total",)), file=out)
    if rep.get("peak_memory_mib") is not None:
        print(f"memory:     peak {rep['peak_memory_mib']:,.0f} MiB", file=out)
    print(f"\nOutputs in {result.outdir}:", file=out)
    names = [os.path.relpath(p, result.outdir) for p in result.outputs]
    width = max((len(n) for n in names), default=0)
    for p, name in zip(result.outputs, names):
        print(f"  {name:{width}s}  {_size_text(p)}".rstrip(), file=out)


def _size_text(path: str) -> str:
    """A file's (or a folder's files') size as "12.3 MB" ("" when it is gone)."""
    if os.path.isdir(path):
        size = sum(os.path.getsize(os.path.join(d, f)) for d, _, files in os.walk(path) for f in files)
    elif os.path.isfile(path):
        size = os.path.getsize(path)
    else:
        return ""
    for unit, scale in (("GB", 1e9), ("MB", 1e6), ("kB", 1e3)):
        if size >= scale:
            return f"{size / scale:,.1f} {unit}"
    return f"{size} B"


def main(argv: list[str] | None = None) -> int:
    """The ``cityseam`` command; returns the exit code (see the module doc)."""
    in_main_thread = threading.current_thread() is threading.main_thread()
    previous = signal.signal(signal.SIGTERM, _on_sigterm) if in_main_thread else None
    try:
        try:
            return _main(argv)
        finally:
            sys.stdout.flush()  # --help and --version too: a closed pipe shows here, not at interpreter exit
    except BrokenPipeError:
        _quiet_streams()
        return EXIT_SIGPIPE
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)


def _main(argv: list[str] | None) -> int:
    parser = _Parser(prog="cityseam", description=(
        "Seamless, watertight terrain-and-building surfaces and CFD volume meshes from GIS footprints and DEMs."))
    parser.add_argument("--version", action="version", version=f"cityseam {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)
    p_run = sub.add_parser("run", help="run the configured pipeline and write the outputs and report.json")
    p_run.add_argument("config", help="the site configuration (TOML)")
    p_run.add_argument("--out", help="output folder (default: [output] dir of the config)")
    p_run.add_argument("--quiet", action="store_true", help="no progress output")
    p_check = sub.add_parser("check", help="validate the config and the inputs; print the accounting")
    p_check.add_argument("config", help="the site configuration (TOML)")
    p_solve = sub.add_parser("solve", help="run the wind study's OpenFOAM cases in DIR/study (then the comfort "
                             "maps when [study] climate is set)")
    p_solve.add_argument("dir", help="the output folder of `cityseam run` with a [study] section")
    p_solve.add_argument("--jobs", type=int, default=None,
                         help="cases at a time (default: cores // [case] processors)")
    p_comfort = sub.add_parser("comfort", help="write the pedestrian wind-comfort maps of a solved study into "
                               "DIR/comfort")
    p_comfort.add_argument("dir", help="the output folder of `cityseam run` with a solved study")
    p_val = sub.add_parser("validate", help="score CitySeam against a wind-tunnel benchmark (cityseam.validate)")
    p_val.add_argument("benchmark", choices=["aij"], help="the benchmark: aij (AIJ urban wind environment)")
    p_val.add_argument("--case", default="A", help="the case folder's id (default A)")
    p_val.add_argument("--out", help="output folder (default: validation_aij_<case>)")
    p_val.add_argument("--data", help="the cleaned-format data folder (default: samples/aij)")
    p_val.add_argument("--engine", default="gmsh", help="volume mesher (default gmsh)")
    p_val.add_argument("--cells-per-side", type=int, default=12, help="cells along a building side (default 12)")
    p_val.add_argument("--iterations", type=int, default=400, help="simpleFoam iterations (default 400)")
    p_val.add_argument("--rescore", action="store_true", help="re-sample and re-score the solution in --out")
    p_val.add_argument("--table", action="store_true", help="print the Markdown table of --out's validation.json "
                       "(runs the validation first when there is none)")
    p_val.add_argument("--into", action="append", metavar="FILE", help="also put the table between the "
                       "cityseam-validate-aij markers of FILE (repeatable: README.md, bench/validation.md)")
    args = parser.parse_args(argv)

    progress = ProgressPrinter()
    try:
        if args.command in ("solve", "comfort"):
            from .study.cli import run_study_command

            return run_study_command(args)
        if args.command == "validate":
            from .validate.run import run_validate_command

            return run_validate_command(args)
        from . import config as config_mod
        from . import pipeline

        cfg = config_mod.load(args.config)
        if args.command == "check":
            summary = pipeline.check(cfg, progress=progress)
            progress.close()
            _print_accounting(summary, sys.stdout)
            print(f"config OK: {args.config}")
            sys.stdout.flush()
            return EXIT_OK
        result = pipeline.run(cfg, args.out, progress=(lambda m, f: None) if args.quiet else progress)
        progress.close()
        _print_run_summary(result, sys.stdout)
        sys.stdout.flush()
        return EXIT_OK
    except BrokenPipeError:
        _quiet_streams()
        return EXIT_SIGPIPE
    except CitySeamError as exc:
        progress.close()
        print(f"cityseam: error: {exc}", file=sys.stderr)
        return EXIT_INPUT
    except Cancelled as exc:
        progress.close()
        print(f"cityseam: {exc}", file=sys.stderr)
        return EXIT_INPUT
    except Terminated:
        progress.close()
        print("cityseam: terminated (SIGTERM)", file=sys.stderr)
        return EXIT_SIGTERM
    except KeyboardInterrupt:
        progress.close()
        print("cityseam: interrupted", file=sys.stderr)
        return EXIT_SIGINT
    except Exception:
        progress.close()
        print("cityseam: internal error (please report it with this trace):", file=sys.stderr)
        traceback.print_exc()
        return EXIT_INTERNAL
