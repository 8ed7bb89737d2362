"""The run report: report.json with the accounting of every stage, timings and outputs."""
from __future__ import annotations

import json
import platform
import time
from contextlib import contextmanager

import numpy as np

from cityseam import __version__

from .io_util import atomic_open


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

    def add_outputs(self, paths) -> None:
        self.data["outputs"].extend(str(p) for p in paths)

    def finish(self, status: str, error: str | None = None) -> None:
        self.data["status"] = status
        if error:
            self.data["error"] = error
        self.data["timings_s"]["total"] = round(sum(v for k, v in self.data["timings_s"].items() if k != "total"), 4)

    def write(self, path: str) -> str:
        with atomic_open(path, "w", encoding="utf-8") as fh:
            json.dump(_jsonable(self.data), fh, indent=1, sort_keys=False)
            fh.write("\n")
        return path
