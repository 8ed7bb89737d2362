"""The union-engine interface: one cluster of footprints in, one Building out.

Engines are registered by name (see :data:`cityseam.union.UNION_ENGINES`); the walk
and OpenCASCADE are two engines behind one interface and one test suite.
"""
from __future__ import annotations

from typing import Protocol

from cityseam.core.model import Building, Cluster
from cityseam.core.tolerances import Tolerances


class UnionEngine(Protocol):
    """Computes the external boundary of the union of a cluster's prisms."""

    name: str

    def unite_cluster(self, cluster: Cluster, tol: Tolerances, options: dict) -> Building:
        """Return the union of ``cluster`` as a Building (polyhedra, volume, area, bottom outlines).

        options: {"non_manifold": "separate" | "bridge"} and engine-specific keys.
        Raises cityseam.union.UnionFailed when the engine cannot do this cluster.
        """
        ...
