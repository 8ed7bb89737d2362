"""Progress text of the long stages: counts with their rate and the time left."""
import re

import numpy as np

from cityseam.core.model import Footprint, count_rate
from cityseam.core.tolerances import Tolerances
from cityseam.union.cluster import cluster_footprints
from cityseam.union.runner import unite


def test_count_rate_gives_the_rate_and_the_time_left_at_that_rate():
    assert count_rate(0, 100, 0.0, "clusters") == "0/100 clusters"
    assert count_rate(30, 100, 3.0, "clusters") == "30/100 clusters, 10/s, about 7 s left"
    assert count_rate(1_000, 1_000_000, 10.0, "domains") == "1,000/1,000,000 domains, 100/s, about 2.8 h left"
    assert count_rate(600, 1_800, 60.0, "domains") == "600/1,800 domains, 10/s, about 2.0 min left"
    assert count_rate(100, 100, 4.0, "clusters") == "100/100 clusters, 25/s in 4.0 s"


def test_the_union_reports_its_clusters_with_a_rate_and_ends_at_one():
    def square(fid, x0):
        shell = np.array([[x0, 0], [x0 + 10, 0], [x0 + 10, 10], [x0, 10]], float)
        return Footprint(fid=fid, building_id=fid, shell=shell, holes=[], base=0.0, top=10.0)

    tol = Tolerances()
    clusters = cluster_footprints([square(f"b{i}", 20.0 * i) for i in range(5)], tol)
    calls = []
    buildings, _ = unite(clusters, "walk", tol, {"non_manifold": "separate"}, lambda m, f: calls.append((m, f)))
    assert len(buildings) == 5
    assert calls[0] == ("union (walk): 5 clusters", 0.0)
    assert calls[-1][1] == 1.0
    assert re.fullmatch(r"union \(walk\): 5/5 clusters, [\d,]+/s in \d+\.\d s", calls[-1][0]), calls[-1][0]
    assert [f for _, f in calls] == sorted(f for _, f in calls)
