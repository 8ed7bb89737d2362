"""Clustering and the OpenCASCADE union engine: hand cases with exact answers, then OKC."""
import numpy as np
import pytest

from cityseam.model import Footprint
from cityseam.tolerances import Tolerances
from cityseam.union.cluster import cluster_footprints, touching_pairs

TOL = Tolerances.from_precision(0.001)


def rect(x0, y0, x1, y1):
    return np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]], dtype=float)


def fp(fid, shell, base=0.0, top=10.0, holes=(), building=None):
    return Footprint(fid=fid, building_id=building or fid, shell=np.asarray(shell, float),
                     holes=[np.asarray(h, float) for h in holes], base=base, top=top)


# ---- clustering -------------------------------------------------------------------------------

def test_cluster_overlap_touch_corner_gap_and_height():
    fps = [
        fp("a", rect(0, 0, 10, 10)),
        fp("b", rect(5, 5, 15, 15)),             # overlaps a
        fp("c", rect(15, 0, 20, 5)),              # touches b at the corner (15, 5)
        fp("d", rect(30, 0, 40, 10)),             # isolated
        fp("e", rect(40.0005, 0, 50, 10)),        # 0.5 mm from d: touches within precision
        fp("f", rect(60, 0, 70, 10)),
        fp("g", rect(70, 0, 80, 10), 20.0, 30.0),  # shares an edge with f but floats above it: apart
        fp("h", rect(80, 0, 90, 10), 10.0, 12.0),  # shares an edge with g, heights [10,12] vs [20,30]: apart
        fp("i", rect(100, 0, 110, 10), 0.0, 20.0),
        fp("j", rect(110, 0, 120, 10), 20.0, 25.0),  # touches i only along the edge at z = 20: together
    ]
    clusters = cluster_footprints(fps, TOL)
    got = [[f.fid for f in c.footprints] for c in clusters]
    assert got == [["a", "b", "c"], ["d", "e"], ["f"], ["g"], ["h"], ["i", "j"]]
    assert [c.cid for c in clusters] == ["c00000", "c00001", "c00002", "c00003", "c00004", "c00005"]
    assert touching_pairs(fps, TOL).tolist() == [[0, 1], [1, 2], [3, 4], [8, 9]]


def test_cluster_gap_beyond_precision_and_courtyard():
    court = fp("yard", rect(0, 0, 30, 30), holes=[rect(10, 10, 20, 20)[::-1]])
    inside = fp("kiosk", rect(12, 12, 14, 14))    # inside the courtyard, not touching
    wall = fp("lean", rect(15, 10, 16, 11))       # touches the courtyard wall from inside
    far = fp("far", rect(30.002, 0, 40, 10))      # 2 mm away
    clusters = cluster_footprints([court, inside, wall, far], TOL)
    assert [[f.fid for f in c.footprints] for c in clusters] == [["yard", "lean"], ["kiosk"], ["far"]]


def test_cluster_building_id_keeps_parts_together_and_is_deterministic():
    fps = [fp("p1", rect(0, 0, 1, 1), building="B"), fp("x", rect(5, 0, 6, 1)), fp("p2", rect(50, 0, 51, 1), building="B")]
    a = cluster_footprints(fps, TOL)
    b = cluster_footprints(list(fps), TOL)
    assert [[f.fid for f in c.footprints] for c in a] == [["p1", "p2"], ["x"]]
    assert [(c.cid, [f.key for f in c.footprints]) for c in a] == [(c.cid, [f.key for f in c.footprints]) for c in b]
    assert cluster_footprints([], TOL) == []
