"""The run report: report.json with the accounting of every stage, timings and outputs."""
from __future__ import annotations

import json
import platform
import time
from contextlib import contextmanager

import numpy as np

from cityseam import __version__

from .io_util import atomic_open


def peak_memory_mib() -> float | None:
    """This process's peak resident memory so far (MiB): VmHWM of /proc/self/status (Linux), else
    getrusage's ru_maxrss (KiB on Linux, bytes on macOS); None where neither is available."""
    try:
        with open("/proc/self/status") as fh:
            for line in fh:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1]) / 1024.0
    except (OSError, ValueError, IndexError):
        pass
    try:
        import resource
        import sys

        rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
        return rss / 2 ** 20 if sys.platform == "darwin" else rss / 1024.0
    except (ImportError, OSError):
        return None


def _jsonable(obj):
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _jsonable(obj.tolist())
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, np.floating):
        return float(obj)
    if isinstance(obj, np.bool_):
        return bool(obj)
    return obj


class Report:
    """Collects sections (footprints, buildings, surface, domain, mesh), timings and outputs."""

    def __init__(self, config_source: str = "", config: dict | None = None):
        self.data: dict = {
            "cityseam": __version__,
            "python": platform.python_version(),
            "config": config_source,
            "settings": config or {},
            "status": "running",
            "timings_s": {},
            "outputs": [],
        }

    def section(self, name: str, values: dict) -> None:
        """Set (or merge into) a top-level section."""
        self.data.setdefault(name, {}).update(_jsonable(values))

    @contextmanager
    def timed(self, stage: str):
        """Time a stage into timings_s[stage] (seconds)."""
        t0 = time.perf_counter()
        try:
            yield
        finally:
            self.data["timings_s"][stage] = round(time.perf_counter() - t0, 4)
            peak = peak_memory_mib()
            if peak is not None:  # the process's peak so far: the stage that raised it is where it was reached
                self.data.setdefault("peak_memory_mib_after", {})[stage] = round(peak, 1)

    def add_outputs(self, paths) -> None:
        self.data["outputs"].extend(str(p) for p in paths)

    def finish(self, status: str, error: str | None = None) -> None:
        self.data["status"] = status
        if error:
            self.data["error"] = error
        self.data["timings_s"]["total"] = round(sum(v for k, v in self.data["timings_s"].items() if k != "total"), 4)
        peak = peak_memory_mib()
        if peak is not None:
            self.data["peak_memory_mib"] = round(peak, 1)

    def write(self, path: str) -> str:
        with atomic_open(path, "w", encoding="utf-8") as fh:
            json.dump(_jsonable(self.data), fh, indent=1, sort_keys=False)
            fh.write("\n")
        return path
