"""A cluster the configured engine cannot unite gets a second try with the other engine."""
import numpy as np
import pytest

from cityseam.core.model import Footprint
from cityseam.core.tolerances import Tolerances
from cityseam.union import UNION_ENGINES, UnionFailed
from cityseam.union.cluster import cluster_footprints
from cityseam.union.runner import unite


def square(fid, x0, y0, size=10.0, top=10.0):
    shell = np.array([[x0, y0], [x0 + size, y0], [x0 + size, y0 + size], [x0, y0 + size]], float)
    return Footprint(fid=fid, building_id=fid, shell=shell, holes=[], base=0.0, top=top)


class Broken:
    name = "broken"

    def unite_cluster(self, cluster, tol, options):
        raise UnionFailed("step bound reached")


@pytest.fixture
def overlapping():
    tol = Tolerances()
    # two 10 x 10 x 10 squares overlapping by 5 x 10: the union is 15 x 10 x 10 = 1500 m^3
    return cluster_footprints([square("a", 0, 0), square("b", 5, 0)], tol), tol


def test_walk_failure_falls_back_to_occ(overlapping):
    clusters, tol = overlapping
    with UNION_ENGINES.replaced("walk", Broken):
        buildings, rep = unite(clusters, "walk", tol, {"non_manifold": "separate"})
    assert len(buildings) == 1 and buildings[0].engine == "occ"
    assert abs(buildings[0].volume - 1500.0) < 1e-6
    assert rep["failed_clusters"] == []
    assert rep["fallbacks"] == [{"cluster": clusters[0].cid, "engine": "occ", "reason": "step bound reached"}]
    assert "united by the occ engine" in buildings[0].notes[-1]


def test_both_failing_keeps_separate_solids(overlapping):
    clusters, tol = overlapping
    with UNION_ENGINES.replaced("walk", Broken), UNION_ENGINES.replaced("occ", Broken):
        buildings, rep = unite(clusters, "walk", tol, {"non_manifold": "separate"})
    assert len(buildings) == 2  # kept as separate prisms, reported
    assert rep["failed_clusters"] == [clusters[0].cid]
    assert rep["failures"][0]["reason"] == "step bound reached"
