"""Building union: clustering of touching footprints and the engines that unite them.

Engines ([buildings] engine), in :data:`UNION_ENGINES`: "walk" (the method's external-boundary
walk), "occ" (OpenCASCADE multiFuse; needs FreeCAD's Part module), "crosscheck" (both, compared
per cluster; needs Part too). Add one with ``UNION_ENGINES.register(name, factory)``, ``factory()``
giving a :class:`~cityseam.union.base.UnionEngine`.
"""
from __future__ import annotations

from typing import Optional

from cityseam.core.registry import Registry

from .base import UnionEngine


class UnionFailed(Exception):
    """An engine could not unite one cluster (the run goes on: fallback or separate solids)."""


def _part_check() -> Optional[str]:
    """None when FreeCAD's Part module (OpenCASCADE) can be imported, else why not (imports it: the engine will)."""
    from cityseam.core.model import CitySeamError
    from cityseam.core.occ import part

    try:
        part()
    except CitySeamError as exc:
        return f"FreeCAD's Part module cannot be imported ({exc})"
    return None


UNION_ENGINES = Registry("union engine")
UNION_ENGINES.register("walk", "cityseam.union.walk:WalkEngine")
UNION_ENGINES.register("occ", "cityseam.union.occ:OccEngine", available=_part_check)
UNION_ENGINES.register("crosscheck", "cityseam.union.crosscheck:CrosscheckEngine", available=_part_check)


def get_engine(name: str) -> UnionEngine:
    """A new instance of the engine registered as ``name``.

    Raises RegistryError (a CitySeamError) for an unknown name or an engine this machine cannot run.
    """
    return UNION_ENGINES.lookup(name)()
