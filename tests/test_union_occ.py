"""Clustering and the OpenCASCADE union engine: hand cases with exact answers, then OKC."""
import numpy as np
import pytest

from cityseam.core.model import Footprint
from cityseam.core.tolerances import Tolerances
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
    fps = [fp("p1", rect(0, 0, 1, 1), building="B"), fp("x", rect(5, 0, 6, 1)),
           fp("p2", rect(50, 0, 51, 1), building="B")]
    a = cluster_footprints(fps, TOL)
    b = cluster_footprints(list(fps), TOL)
    assert [[f.fid for f in c.footprints] for c in a] == [["p1", "p2"], ["x"]]
    assert [(c.cid, [f.key for f in c.footprints]) for c in a] == [(c.cid, [f.key for f in c.footprints]) for c in b]
    assert cluster_footprints([], TOL) == []


# ---- the OCC engine on hand cases -------------------------------------------------------------

from cityseam.core.geometry import is_consistently_oriented, is_watertight, ring_area, signed_volume  # noqa: E402
from cityseam.union import UNION_ENGINES, UnionFailed, get_engine  # noqa: E402
from cityseam.union.runner import unite  # noqa: E402
from cityseam.union.solids import prism_volume  # noqa: E402


def tri(*pts):
    """A triangle footprint ring, made counter-clockwise."""
    r = np.asarray(pts, float)
    return r if ring_area(r) > 0 else r[::-1]


# name: (footprints, volume m^3, boundary area m^2, faces, solids, ground outline loops)
HAND = {
    # 10x10 squares overlapping in a 5x5 square: 175 m^2 x 10 m; perimeter 60 m
    "overlap": ([fp("a", rect(0, 0, 10, 10)), fp("b", rect(5, 5, 15, 15))], 1750.0, 2 * 175 + 60 * 10, 10, 1, 1),
    # sharing the edge x = 10: one 20 x 10 box, the shared wall and the split caps disappear
    "shared_edge": ([fp("a", rect(0, 0, 10, 10)), fp("b", rect(10, 0, 20, 10))], 2000.0, 2 * 200 + 60 * 10, 6, 1, 1),
    # touching at the corner (10, 10): a non-manifold vertical edge; OCC keeps two valid solids
    "corner": ([fp("a", rect(0, 0, 10, 10)), fp("b", rect(10, 10, 20, 20))], 2000.0, 2 * (200 + 400), 12, 2, 2),
    # an L from two rectangles: 6x2 + 2x3 = 18 m^2, 3 m high; 6 walls + 2 caps
    "L": ([fp("a", rect(0, 0, 6, 2), 0, 3), fp("b", rect(0, 2, 2, 5), 0, 3)], 54.0, 2 * 18 + 22 * 3, 8, 1, 1),
    # a ring of four wings around a 10x10 courtyard: 30x30 - 10x10 = 800 m^2 x 6 m
    "courtyard_ring": ([fp("s", rect(0, 0, 30, 10), 0, 6), fp("e", rect(20, 10, 30, 30), 0, 6),
                        fp("n", rect(0, 20, 20, 30), 0, 6), fp("w", rect(0, 10, 10, 20), 0, 6)],
                       4800.0, 2 * 800 + (120 + 40) * 6, 10, 1, 2),
    # a bow-tie repaired into two triangles meeting at (5, 5): 25 m^2 each, two solids
    "bowtie": ([fp("t1", tri((0, 0), (5, 5), (0, 10))), fp("t2", tri((10, 0), (10, 10), (5, 5)))],
               500.0, 2 * (2 * 25 + (10 + 2 * 50 ** 0.5) * 10), 10, 2, 2),
    # two 30 m towers bridged at 15..20 m by a part with base > 0: 2 x 3000 + 10 x 6 x 5
    "skybridge": ([fp("t1", rect(0, 0, 10, 10), 0, 30), fp("t2", rect(20, 0, 30, 10), 0, 30),
                   fp("bridge", rect(10, 2, 20, 8), 15, 20)],
                  6300.0, 2 * (2 * 100 + 40 * 30) - 2 * 30 + 2 * 60 + 2 * 10 * 5, 16, 1, 2),
    # an exact duplicate: the union is the box itself
    "duplicate": ([fp("a", rect(0, 0, 10, 10)), fp("b", rect(0, 0, 10, 10))], 1000.0, 600.0, 6, 1, 1),
    # a tower standing on a podium (base = podium top): the podium roof becomes a ring face
    "stacked": ([fp("podium", rect(0, 0, 20, 20), 0, 5), fp("tower", rect(5, 5, 15, 15), 5, 30)],
                2000.0 + 2500.0, 400 + 80 * 5 + 300 + 40 * 25 + 100, 11, 1, 1),
}


@pytest.fixture(scope="module")
def occ():
    return get_engine("occ")


@pytest.mark.parametrize("name", sorted(HAND))
def test_occ_hand_cases(Part, occ, name):
    fps, volume, area, nfaces, nsolids, nloops = HAND[name]
    clusters = cluster_footprints(fps, TOL)
    assert len(clusters) == 1, "every hand case is one cluster"
    b = occ.unite_cluster(clusters[0], TOL, {"non_manifold": "separate"})
    assert b.engine == "occ" and b.bid == "c00000" and b.members == [f.key for f in fps]
    assert b.shape.isValid()
    assert b.volume == pytest.approx(volume, rel=1e-12) and b.shape.Volume == pytest.approx(volume, rel=1e-12)
    assert b.area == pytest.approx(area, rel=1e-12)
    assert len(b.shape.Faces) == nfaces
    assert len(b.shape.Solids) == nsolids == len(b.polyhedra)
    assert sum(len(p.faces) for p in b.polyhedra) == nfaces
    for p in b.polyhedra:
        t = p.triangles()
        assert is_watertight(t) and is_consistently_oriented(t)
        assert signed_volume(p.vertices, t) > 0
    assert sum(signed_volume(p.vertices, p.triangles()) for p in b.polyhedra) == pytest.approx(volume, rel=1e-12)
    assert len(b.bottom_outlines) == nloops
    for loop in b.bottom_outlines:
        assert loop.shape[1] == 3 and np.all(loop[:, 2] == 0.0)
    if nsolids > 1:
        assert any("separate solids" in n for n in b.notes)


def test_occ_outline_orientation_and_area(Part, occ):
    fps = HAND["courtyard_ring"][0]
    b = occ.unite_cluster(cluster_footprints(fps, TOL)[0], TOL, {})
    areas = sorted(ring_area(loop[:, :2]) for loop in b.bottom_outlines)
    assert areas == pytest.approx([-100.0, 900.0])  # the hole clockwise, the outer loop counter-clockwise
    bo = occ.unite_cluster(cluster_footprints(HAND["overlap"][0], TOL)[0], TOL, {})
    assert len(bo.bottom_outlines[0]) == 8 and ring_area(bo.bottom_outlines[0][:, :2]) == pytest.approx(175.0)
    sky = occ.unite_cluster(cluster_footprints(HAND["skybridge"][0], TOL)[0], TOL, {})
    assert sorted(ring_area(loop[:, :2]) for loop in sky.bottom_outlines) == pytest.approx([100.0, 100.0])


def test_occ_singleton_passes_through(Part, occ):
    c = cluster_footprints([fp("yard", rect(0, 0, 10, 10), 0, 5, holes=[rect(3, 3, 7, 7)[::-1]])], TOL)[0]
    b = occ.unite_cluster(c, TOL, {})
    assert b.volume == 420.0 and b.shape.isValid() and b.shape.Volume == pytest.approx(420.0)
    assert len(b.polyhedra[0].faces) == 10 and b.notes == []
    assert sorted(ring_area(loop[:, :2]) for loop in b.bottom_outlines) == pytest.approx([-16.0, 100.0])
    floating = occ.unite_cluster(cluster_footprints([fp("canopy", rect(0, 0, 4, 4), 3, 4)], TOL)[0], TOL, {})
    assert floating.bottom_outlines == [] and floating.volume == 16.0


def test_occ_bridge_option_is_noted(Part, occ):
    b = occ.unite_cluster(cluster_footprints(HAND["corner"][0], TOL)[0], TOL, {"non_manifold": "bridge"})
    assert len(b.shape.Solids) == 2 and any("bridge" in n for n in b.notes)


# ---- the runner: every cluster, failures contained ----------------------------------------------

class _FailsOnPairs:
    """A test engine: fails every cluster with more than one member, else delegates to OCC."""

    name = "failing"

    def __init__(self):
        from cityseam.union.occ import OccEngine
        self.occ = OccEngine()

    def unite_cluster(self, cluster, tol, options):
        if len(cluster.footprints) > 1:
            raise UnionFailed(f"cluster {cluster.cid}: refused for the test")
        return self.occ.unite_cluster(cluster, tol, options)


def test_unite_report_and_failure_containment(Part):
    fps = HAND["overlap"][0] + [fp("lone", rect(100, 0, 110, 10), 0, 4)] + [fp("x", rect(200, 0, 210, 10))]
    clusters = cluster_footprints(fps, TOL)
    messages = []
    buildings, rep = unite(clusters, "occ", TOL, {}, progress=lambda m, f: messages.append((m, f)))
    assert rep["engine"] == "occ" and rep["clusters"] == 3 and rep["count"] == 3 and rep["failed_clusters"] == []
    assert rep["volume_m3"] == pytest.approx(1750.0 + 400.0 + 1000.0)
    assert rep["area_m2"] == pytest.approx(950.0 + (200 + 160) + 600.0)
    assert messages[-1][1] == 1.0

    with UNION_ENGINES.replaced("failing", _FailsOnPairs):
        buildings, rep = unite(clusters, "failing", TOL, {})
    assert rep["failed_clusters"] == ["c00000"] and "refused" in rep["failures"][0]["reason"]
    assert [b.bid for b in buildings] == ["c00000.0", "c00000.1", "c00001", "c00002"]
    assert buildings[0].engine == "separate" and "could not be united" in buildings[0].notes[0]
    # kept as separate (overlapping) solids: the volume is the sum of both prisms
    assert rep["count"] == 4 and rep["volume_m3"] == pytest.approx(2000.0 + 400.0 + 1000.0)


def test_unite_cancel(Part):
    from cityseam.core.model import Cancelled, CancelToken
    token = CancelToken()
    token.cancel()
    with pytest.raises(Cancelled):
        unite(cluster_footprints(HAND["L"][0], TOL), "occ", TOL, {}, cancel=token)


# ---- Oklahoma City (155 disjoint footprints) ----------------------------------------------------

OKC_PRISM_VOLUME = 6_275_793.0  # about (issue 2); the exact sum depends on the snap grid


def okc_footprints():
    """The OKC footprints in the local frame and the frame, through the ingest (samples/okc/okc.toml)."""
    from conftest import OKC_TOML

    from cityseam import config
    from cityseam.footprints.load import load_footprints
    cfg = config.load(OKC_TOML)
    fset = load_footprints(cfg["footprints"], cfg["project"], TOL)
    return fset.footprints, fset.frame


@pytest.fixture(scope="module")
def okc_union():
    fps, frame = okc_footprints()
    clusters = cluster_footprints(fps, TOL)
    buildings, rep = unite(clusters, "occ", TOL, {})
    return fps, clusters, buildings, rep


def test_okc_union_volume_equals_prism_sum(Part, okc_union):
    from cityseam.union.solids import prism_volume
    fps, clusters, buildings, rep = okc_union
    assert len(fps) == 155
    assert len(clusters) == 155 and rep["clusters"] == 155  # the footprints are disjoint
    assert rep["failed_clusters"] == [] and rep["count"] == 155
    total = sum(prism_volume(f) for f in fps)
    assert total == pytest.approx(OKC_PRISM_VOLUME, rel=1e-5)
    assert rep["volume_m3"] == pytest.approx(total, rel=1e-9)
    assert sum(b.shape.Volume for b in buildings) == pytest.approx(total, rel=1e-9)
    for b in buildings:
        assert b.shape.isValid() and b.shape.Volume > 0
        t = b.polyhedra[0].triangles()
        assert is_watertight(t) and signed_volume(b.polyhedra[0].vertices, t) == pytest.approx(b.volume, rel=1e-9)
        assert len(b.bottom_outlines) == 1


def test_okc_multifuse_agrees(Part, okc_union):
    """A plain multiFuse of all 155 prisms (the peer) gives the same volume and 155 solids."""
    from cityseam.union.solids import prism_solid
    fps, _, _, rep = okc_union
    solids = [prism_solid(f) for f in fps]
    fused = solids[0].multiFuse(solids[1:], TOL.fuzzy)
    assert len(fused.Solids) == 155
    assert fused.Volume == pytest.approx(rep["volume_m3"], rel=1e-9)


def test_unite_reports_notes_and_solids(Part):
    fps = HAND["corner"][0] + [fp("lone", rect(100, 0, 110, 10), 0, 4)]
    buildings, rep = unite(cluster_footprints(fps, TOL), "occ", TOL, {})
    assert rep["count"] == 2 and rep["solids"] == 3
    assert [n["building"] for n in rep["notes"]] == ["c00000"] and "separate solids" in rep["notes"][0]["note"]


# ---- real Boston clusters (tests/data/union_occ/PROVENANCE.md) ----------------------------------

def _boston_cluster(name):
    import json
    import os

    from conftest import DATA
    with open(os.path.join(DATA, "union_occ", "boston_clusters.json")) as fh:
        entry = json.load(fh)[name]
    fps = [Footprint(fid=d["key"], building_id=d["key"], shell=np.array(d["shell"]),
                     holes=[np.array(h) for h in d["holes"]], base=d["base"], top=d["top"])
           for d in entry["footprints"]]
    return cluster_footprints(fps, TOL)


def test_boston_collinear_walls_give_a_watertight_boundary(Part, occ):
    from cityseam.union.solids import _degenerate, polyhedron_triangles, prism_volume
    clusters = _boston_cluster("boston_collinear_walls")
    assert len(clusters) == 1 and len(clusters[0].footprints) == 2
    b = occ.unite_cluster(clusters[0], TOL, {})
    assert b.shape.isValid() and len(b.polyhedra) == 1
    t = polyhedron_triangles(b.polyhedra[0])
    assert is_watertight(t) and is_consistently_oriented(t)
    assert not _degenerate(b.polyhedra[0].vertices, t, 1e-9).any()
    assert signed_volume(b.polyhedra[0].vertices, t) == pytest.approx(b.volume, rel=1e-6)
    # the two touch along their collinear walls without overlapping, so the union keeps all of both:
    # its volume is the prisms' sum to rounding (prism_volume's shoelace on 4 km coordinates is only
    # good to ~1e-10 relative, and differs by that much between numpy 1.26 and Debian 13's numpy 2.2)
    import shapely
    a, c = (shapely.Polygon(f.shell, f.holes) for f in clusters[0].footprints)
    assert a.intersects(c) and a.intersection(c).area == 0.0
    assert b.volume == pytest.approx(sum(prism_volume(f) for f in clusters[0].footprints), rel=1e-9)


def test_boston_nonmanifold_cluster_is_kept_separate(Part, occ):
    clusters = _boston_cluster("boston_nonmanifold_edge")
    assert len(clusters) == 1 and len(clusters[0].footprints) == 4
    with pytest.raises(UnionFailed, match="not closed and manifold"):
        occ.unite_cluster(clusters[0], TOL, {})
    # the runner gives the cluster to the walk, which unites it (no overlapping separate prisms)
    buildings, rep = unite(clusters, "occ", TOL, {})
    assert rep["failed_clusters"] == [] and rep["count"] == 1
    assert rep["fallbacks"][0]["cluster"] == clusters[0].cid and rep["fallbacks"][0]["engine"] == "walk"
    assert "not closed and manifold" in rep["fallbacks"][0]["reason"]
    (b,) = buildings
    assert b.engine == "walk"
    tri = [p.triangles() for p in b.polyhedra]
    assert all(is_watertight(t) for t in tri)
    assert abs(sum(signed_volume(p.vertices, t) for p, t in zip(b.polyhedra, tri)) - b.volume) < 1e-6 * b.volume
    assert b.volume <= sum(prism_volume(fp) for fp in clusters[0].footprints) + 1e-6
