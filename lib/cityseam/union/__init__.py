"""Building union: clustering of touching footprints and the engines that unite them.

Engines: "occ" (OpenCASCADE multiFuse), "walk" (the method's external-boundary walk),
"crosscheck" (both, compared per cluster). Register new ones with :func:`register_engine`.
"""
from __future__ import annotations

from typing import Callable

from .base import UnionEngine

ENGINES: dict[str, Callable[[], UnionEngine]] = {}


class UnionFailed(Exception):
    """An engine could not unite one cluster (the run goes on: fallback or separate solids)."""


def register_engine(name: str, factory: Callable[[], UnionEngine]) -> None:
    """Make an engine available under ``name`` ([buildings] engine = name)."""
    ENGINES[name] = factory


def get_engine(name: str) -> UnionEngine:
    """Instantiate a registered engine by name (importing the built-in ones first)."""
    _load_builtin()
    if name not in ENGINES:
        raise KeyError(f"unknown union engine {name!r}; available: {sorted(ENGINES)}")
    return ENGINES[name]()


def _load_builtin() -> None:
    import importlib

    for mod in ("occ", "walk", "crosscheck"):
        try:
            importlib.import_module(f"{__name__}.{mod}")
        except ModuleNotFoundError as exc:
            if exc.name != f"{__name__}.{mod}":
                raise
