"""The crosscheck engine: walk and OCC on the same clusters, compared; the report dict."""
import numpy as np
import pytest

from cityseam.core.model import Building, Cluster, Footprint
from cityseam.core.tolerances import Tolerances
from cityseam.union import get_engine
from cityseam.union.crosscheck import CrosscheckEngine, compare_buildings, crosscheck_report, snap_bounds

TOL = Tolerances()


def box(x0, y0, x1, y1, base=0.0, top=1.0, fid="p", holes=()):
    shell = np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]], float)
    return Footprint(fid, "b", shell, [np.asarray(h, float) for h in holes], base, top)


CLUSTERS = [
    Cluster("overlap", [box(0, 0, 2, 2, fid="a"), box(1, 1, 3, 3, 0, 2, fid="b")]),
    Cluster("shared", [box(0, 0, 1, 1, fid="c"), box(1, 0, 2, 1, 0, 2, fid="d")]),
    Cluster("court", [box(0, 0, 3, 3, fid="e", holes=[[[1, 1], [1, 2], [2, 2], [2, 1]]])]),
    Cluster("sky", [box(0, 0, 1, 1, 0, 10, fid="f"), box(3, 0, 4, 1, 0, 10, fid="g"), box(1, 0, 3, 1, 5, 6, fid="h")]),
    Cluster("edge", [box(0, 0, 1, 1, 0, 1, fid="i"), box(1, 0, 2, 1, 1, 2, fid="j")]),
    Cluster("rotated", [Footprint("k", "b", np.array([[0, 0], [2, 0.3], [1.7, 2.3], [-0.3, 2]]), [], 0, 3),
                        box(1, 1, 3, 3, 0, 2, fid="l")]),
]


def test_agrees_on_hand_clusters(Part):
    eng = get_engine("crosscheck")
    assert isinstance(eng, CrosscheckEngine)
    for cl in CLUSTERS:
        b = eng.unite_cluster(cl, TOL, {})
        assert b.engine == "walk", (cl.cid, eng.results[-1])
        assert any("agree" in n for n in b.notes)
    rep = eng.report()
    assert rep["checked"] == len(CLUSTERS) and rep["agreed"] == len(CLUSTERS) and rep["disagreed"] == []
    assert rep["max_volume_rel"] is not None
    assert rep["max_symdiff_rel"] <= 1e-6


def test_disagreement_is_listed(Part, monkeypatch):
    """A walk that loses a part must be caught by volume, area and the symmetric difference."""
    from cityseam.union.walk import WalkEngine

    eng = CrosscheckEngine()
    real = WalkEngine.unite_cluster_detail

    def broken(self, cluster, tol, options):
        return real(self, Cluster(cluster.cid, cluster.footprints[:1]), tol, options)

    monkeypatch.setattr(WalkEngine, "unite_cluster_detail", broken)
    b = eng.unite_cluster(CLUSTERS[0], TOL, {})
    assert b.engine == "occ" and any("disagree" in n for n in b.notes)
    rep = eng.report()
    assert rep["disagreed"] == ["overlap"] and rep["agreed"] == 0
    problems = " ".join(rep["details"][0]["problems"])
    assert "volume" in problems and "area" in problems and "symmetric difference" in problems


def test_walk_failure_falls_back_to_occ(Part, monkeypatch):
    from cityseam.union import UnionFailed
    from cityseam.union.walk import WalkEngine

    def fail(self, cluster, tol, options):
        raise UnionFailed("boom")

    monkeypatch.setattr(WalkEngine, "unite_cluster_detail", fail)
    eng = CrosscheckEngine()
    b = eng.unite_cluster(CLUSTERS[1], TOL, {})
    assert b.engine == "occ"
    rep = eng.report()
    assert rep["walk_failed"] == ["shared"] and rep["disagreed"] == ["shared"]


def test_compare_without_symdiff_and_bbox():
    from cityseam.union.walk import WalkEngine

    w = WalkEngine().unite_cluster(CLUSTERS[0], TOL, {})
    moved = Building(w.bid, w.members, [type(p)(p.vertices + np.array([0.01, 0, 0]), p.faces) for p in w.polyhedra],
                     w.volume, w.area, "walk")
    res = compare_buildings(moved, w, TOL, symdiff=False)
    assert not res["agree"] and any("bounding boxes" in p for p in res["problems"])
    assert res["symdiff_rel"] is None


def test_snap_bounds_zero_without_rounding():
    assert snap_bounds(CLUSTERS[0], 0, TOL) == (0.0, 0.0)
    dv, da = snap_bounds(CLUSTERS[5], 2, TOL)
    assert 0 < dv < 0.05 and 0 < da < 0.1


def test_report_of_nothing():
    assert crosscheck_report([])["checked"] == 0


# ---- real data: Boston (overlaps, row houses sharing walls) ------------------------------------

@pytest.fixture(scope="module")
def boston_clusters():
    import os

    from conftest import DATA

    from cityseam import config
    from cityseam.footprints.load import load_footprints
    from cityseam.union.cluster import cluster_footprints

    path = os.path.join(DATA, "boston", "boston_buildings_utm19n.gpkg")
    cfg = config.from_dict({"footprints": {"path": path, "floors_field": "stories", "floor_height": 3.5,
                                           "default_height": 3.5}}, source="test", base_dir=DATA)
    fps = load_footprints(cfg["footprints"], cfg["project"], TOL).footprints
    clusters = cluster_footprints(fps, TOL)
    return [c for c in clusters if len(c.footprints) > 1]


@pytest.mark.slow
def test_boston_multi_part_clusters_agree(Part, boston_clusters):
    """Every Boston cluster of touching or overlapping footprints: walk == OCC (volume, area, bbox);
    the symmetric difference through OCC cut on every 10th cluster (it is the slow part)."""
    eng = CrosscheckEngine()
    for k, cl in enumerate(boston_clusters[:400]):
        eng.unite_cluster(cl, TOL, {"symdiff": k % 10 == 0})
    rep = eng.report()
    # OCC fails on some clusters (fuse not closed, cut invalid on coincident faces): those are
    # reported; every cluster where OCC gives an answer agrees with the walk
    occ_side = set(rep["occ_failed"])
    bad = [d for d in rep["details"] if d["cluster"] not in occ_side
           and not all("OpenCASCADE" in p for p in d["problems"])]
    assert rep["walk_failed"] == []
    assert bad == [], bad[:5]
    assert rep["agreed"] >= 0.9 * rep["checked"]


# ---- real data: an OSM cluster whose roof has a hole touching its outline (tests/data/regressions) --

def test_osm_tower_touching_its_podium_outline_agrees_with_occ(Part):
    """okc_osm_c00416: a 45 m tower inside a 6 m building, touching its outline at one vertex, so the
    6 m roof has a hole touching its outer loop there. The walk's shell must become a valid OCC solid
    and agree with OCC's fuse on every cluster: volume, area and the symmetric difference."""
    import os

    from conftest import DATA

    from cityseam import config
    from cityseam.footprints.load import load_footprints
    from cityseam.union.cluster import cluster_footprints

    base = os.path.join(DATA, "regressions")
    cfg = config.from_dict({"footprints": {"path": "okc_osm_c00416.geojson", "height_field": "height_m",
                                           "default_height": 6.0}}, source="test", base_dir=base)
    fps = load_footprints(cfg["footprints"], cfg["project"], TOL).footprints
    clusters = cluster_footprints(fps, TOL)
    assert sorted(len(c.footprints) for c in clusters) == [1, 3]
    eng = CrosscheckEngine()
    for cl in clusters:
        b = eng.unite_cluster(cl, TOL, {})
        res = eng.results[-1]
        assert b.engine == "walk" and res["agree"], (cl.cid, res["problems"])
        assert res["volume_rel"] <= 1e-9 and res["area_rel"] <= 1e-9
        assert res["symdiff_rel"] is not None and res["symdiff_rel"] <= 1e-6
    rep = eng.report()
    assert rep["checked"] == rep["agreed"] == 2 and rep["disagreed"] == []
