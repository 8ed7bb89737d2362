"""The 3D walk (engine "walk") on hand cases with answers computed on paper, and on OKC.

Each case: exact volume, boundary area, face count (coplanar faces merged), shell count, ground
outlines; every shell watertight, consistently oriented, positive volume, a valid Part.Solid.
"""
import numpy as np
import pytest

from cityseam.core.geometry import is_consistently_oriented, is_watertight, ring_area, signed_volume
from cityseam.core.model import Cluster, Footprint
from cityseam.core.tolerances import Tolerances
from cityseam.union import get_engine
from cityseam.union.walk import WalkEngine, walk_solid
from cityseam.union.walk3d import grid_prisms, unite_prisms

TOL = Tolerances()


def box(x0, y0, x1, y1, base=0.0, top=1.0, holes=(), fid="p"):
    shell = np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]], float)
    return Footprint(fid, "b", shell, [np.asarray(h, float) for h in holes], base, top)


HOLE = [[1, 1], [1, 2], [2, 2], [2, 1]]  # clockwise

CASES = {
    # name: (parts, shells, faces per shell, volume, area, ground outline loops, non-manifold notes)
    "cube": ([box(0, 0, 1, 1)], 1, [6], 1.0, 6.0, 1, 0),
    "two overlapping": ([box(0, 0, 2, 2), box(1, 1, 3, 3)], 1, [10], 7.0, 26.0, 1, 0),
    "shared face (coincident walls)": ([box(0, 0, 1, 1), box(1, 0, 2, 1)], 1, [6], 2.0, 10.0, 1, 0),
    "shared wall, two heights": ([box(0, 0, 1, 1, 0, 1), box(1, 0, 2, 1, 0, 2)], 1, [8], 3.0, 14.0, 1, 0),
    "duplicate": ([box(0, 0, 1, 1), box(0, 0, 1, 1)], 1, [6], 1.0, 6.0, 1, 0),
    "L, two heights": ([box(0, 0, 2, 1, 0, 5), box(0, 1, 1, 2, 0, 3)], 1, [9], 13.0, 42.0, 1, 0),
    "stacked": ([box(0, 0, 2, 2, 0, 1), box(0, 0, 2, 2, 1, 3)], 1, [6], 12.0, 32.0, 1, 0),
    "part inside another": ([box(0, 0, 3, 3, 0, 3), box(1, 1, 2, 2, 0, 1)], 1, [6], 27.0, 54.0, 1, 0),
    "courtyard": ([box(0, 0, 3, 3, holes=[HOLE])], 1, [10], 8.0, 32.0, 2, 0),
    "ring around a courtyard": ([box(0, 0, 3, 1), box(0, 2, 3, 3), box(0, 0, 1, 3), box(2, 0, 3, 3)],
                                1, [10], 8.0, 32.0, 2, 0),
    "T-junction": ([box(0, 0, 2, 2, 0, 2), box(2, 0.5, 3, 1.5, 0, 1)], 1, [10], 9.0, 28.0, 1, 0),
    "skybridge between towers": ([box(0, 0, 1, 1, 0, 10), box(3, 0, 4, 1, 0, 10), box(1, 0, 3, 1, 5, 6)],
                                 1, [14], 22.0, 90.0, 2, 0),
    "corner touch (vertical edge)": ([box(0, 0, 1, 1), box(1, 1, 2, 2)], 2, [6, 6], 2.0, 12.0, 2, 1),
    "cubes along an edge": ([box(0, 0, 1, 1, 0, 1), box(1, 0, 2, 1, 1, 2)], 2, [6, 6], 2.0, 12.0, 1, 1),
    "cubes at a vertex": ([box(0, 0, 1, 1, 0, 1), box(1, 1, 2, 2, 1, 2)], 2, [6, 6], 2.0, 12.0, 1, 1),
    "enclosed void (filled)": ([box(0, 0, 3, 3, 0, 10, holes=[HOLE]), box(0, 0, 3, 3, 10, 11), box(1, 1, 2, 2, 0, 1)],
                               1, [6], 99.0, 150.0, 1, 0),
    "floating canopy": ([box(0, 0, 1, 1, 2, 3)], 1, [6], 1.0, 6.0, 0, 0),
    "sliver apart (1 grid step)": ([box(0, 0, 1, 1), box(1.001, 0, 2, 1)], 2, [6, 6], 1.999, 11.996, 2, 0),
    "sliver overlap (1 grid step)": ([box(0, 0, 1, 1), box(0.999, 0, 2, 1)], 1, [6], 2.0, 10.0, 1, 0),
    "below the grid (snaps shut)": ([box(0, 0, 1, 1), box(1.0004, 0, 2, 1)], 1, [6], 2.0, 10.0, 1, 0),
}


def _check_shells(b):
    for p in b.polyhedra:
        t = p.triangles()
        assert is_watertight(t) and is_consistently_oriented(t)
        assert signed_volume(p.vertices, t) > 0


@pytest.mark.parametrize("name", list(CASES))
def test_hand_cases(name, Part):
    parts, n_shells, n_faces, volume, area, n_outlines, n_nm = CASES[name]
    for k, f in enumerate(parts):
        f.fid = f"{name}:{k}"
    b = WalkEngine().unite_cluster(Cluster(name, parts), TOL, {"non_manifold": "separate"})  # the exact union
    assert b.engine == "walk" and b.bid == name and len(b.members) == len(parts)
    assert len(b.polyhedra) == n_shells
    assert sorted(len(p.faces) for p in b.polyhedra) == sorted(n_faces)
    assert b.volume == pytest.approx(volume, rel=1e-12)
    assert b.area == pytest.approx(area, rel=1e-12)
    assert sum(signed_volume(p.vertices, p.triangles()) for p in b.polyhedra) == pytest.approx(volume, rel=1e-12)
    _check_shells(b)
    assert len(b.bottom_outlines) == n_outlines
    for lp in b.bottom_outlines:
        assert lp.shape[1] == 3 and np.all(lp[:, 2] == 0.0)
    outers = [lp for lp in b.bottom_outlines if ring_area(lp[:, :2]) > 0]
    assert len(outers) >= (1 if n_outlines else 0)
    assert sum(1 for n in b.notes if "non-manifold" in n) == n_nm
    for p in b.polyhedra:
        s = walk_solid(p)
        assert s.isValid() and s.Volume > 0


def test_courtyard_outline_orientation():
    b = WalkEngine().unite_cluster(Cluster("c", [box(0, 0, 3, 3, holes=[HOLE])]), TOL, {})
    areas = sorted(ring_area(lp[:, :2]) for lp in b.bottom_outlines)
    assert areas == pytest.approx([-1.0, 9.0])  # hole clockwise, outer counter-clockwise


def test_void_is_noted():
    parts = CASES["enclosed void (filled)"][0]
    b = WalkEngine().unite_cluster(Cluster("v", parts), TOL, {})
    assert any("enclosed void of 9.000 m^3" in n for n in b.notes)


W = 0.02  # the least bridge width: 20 grid steps
BRIDGED = {  # the volume a bridge W wide adds (the column, bar or cube less its overlap with the two cubes)
    "corner touch (vertical edge)": W * W / 2,
    "cubes along an edge": W * W * (1 + W) - 2 * (W / 2) ** 2,
    "cubes at a vertex": W ** 3 - 2 * (W / 2) ** 3,
}


@pytest.mark.parametrize("name", list(BRIDGED))
def test_bridge_option_closes_contacts(name):
    parts = CASES[name][0]
    b = WalkEngine().unite_cluster(Cluster("b", parts), TOL, {})  # "bridge" is the default
    assert len(b.polyhedra) == 1
    _check_shells(b)
    assert b.volume == pytest.approx(2.0 + BRIDGED[name], rel=1e-9)
    assert any("bridged non-manifold" in n and f"bridge {W:.3f} m wide" in n for n in b.notes)


def test_bad_option_and_empty_cluster():
    from cityseam.union import UnionFailed

    with pytest.raises(UnionFailed):
        WalkEngine().unite_cluster(Cluster("x", [box(0, 0, 1, 1)]), TOL, {"non_manifold": "glue"})
    with pytest.raises(UnionFailed):
        WalkEngine().unite_cluster(Cluster("x", []), TOL, {})


def test_engine_registered():
    assert get_engine("walk").name == "walk"


def test_deterministic_bytes():
    parts = [box(0, 0, 2, 2), box(1, 1, 3, 3, 0, 2), box(0.5, -1, 1.5, 4, 1, 3)]
    a = unite_prisms(grid_prisms(parts, TOL), TOL)
    b = unite_prisms(grid_prisms(parts, TOL), TOL)
    assert a.polyhedra[0].vertices.tobytes() == b.polyhedra[0].vertices.tobytes()
    assert ([lp.tobytes() for f in a.polyhedra[0].faces for lp in f]
            == [lp.tobytes() for f in b.polyhedra[0].faces for lp in f])


def arena(n=38):
    """38 overlapping parts of one arena-like building: rotated stands on a ring, a roof, a pitch."""
    parts = []
    for k in range(n - 2):
        a = 2 * np.pi * k / (n - 2)
        c, s = np.cos(a), np.sin(a)
        r0, r1, w = 30.0, 52.0, 6.5
        pts = np.array([[r0, -w], [r1, -w], [r1, w], [r0, w]])
        rot = np.round(pts @ np.array([[c, s], [-s, c]]), 3)
        parts.append(Footprint(f"stand{k}", "arena", rot, [], 0.0, 12.0 + 4.0 * (k % 3)))
    ts = np.linspace(0, 2 * np.pi, 24, endpoint=False)
    ring = np.round(np.array([[60 * np.cos(t), 60 * np.sin(t)] for t in ts]), 3)
    hole = np.round(np.array([[38 * np.cos(t), 38 * np.sin(t)] for t in ts]), 3)[::-1]
    parts.append(Footprint("roof", "arena", ring, [hole], 16.0, 20.0))  # a canopy over the stands
    pitch = np.array([[-20, -12], [20, -12], [20, 12], [-20, 12]], float)
    parts.append(Footprint("pitch", "arena", pitch, [], 0.0, 0.5))
    return parts


def test_arena_38_parts_against_occ_and_manifold3d(Part):
    import manifold3d as m3

    from cityseam.union.crosscheck import snap_bounds
    from cityseam.union.occ import OccEngine

    parts = arena()
    assert len(parts) == 38
    cl = Cluster("arena", parts)
    b, res = WalkEngine().unite_cluster_detail(cl, TOL, {})
    _check_shells(b)
    assert len(b.polyhedra) == 2  # the stands + roof, and the pitch inside the ring, apart
    dv, da = snap_bounds(cl, res.rounded, TOL)
    occ = OccEngine().unite_cluster(cl, TOL, {})
    assert b.volume == pytest.approx(occ.volume, rel=1e-9, abs=dv)
    assert b.area == pytest.approx(occ.area, rel=1e-9, abs=da)
    ms = []
    for f in parts:
        cs = m3.CrossSection([f.shell, *f.holes], m3.FillRule.Positive)
        ms.append(cs.extrude(f.top - f.base).translate((0.0, 0.0, f.base)))
    assert b.volume == pytest.approx(m3.Manifold.batch_boolean(ms, m3.OpType.Add).volume(), rel=1e-9, abs=dv)
    for p in b.polyhedra:
        assert walk_solid(p).isValid()
    outer = [lp for lp in b.bottom_outlines if ring_area(lp[:, :2]) > 0]
    assert len(outer) == 2  # the stands' ring and the pitch (the roof floats)


def test_unite_clusters_matches_per_cluster():
    clusters = [Cluster(f"c{i}", [box(10 * i, 0, 10 * i + 2, 2, fid=f"a{i}"),
                                  box(10 * i + 1, 1, 10 * i + 3, 3, 0, 2, fid=f"b{i}")])
                for i in range(5)]
    eng = WalkEngine()
    joint = eng.unite_clusters(clusters, TOL, {})
    for cl, b in zip(clusters, joint):
        single = eng.unite_cluster(cl, TOL, {})
        assert b.bid == cl.cid and b.volume == pytest.approx(single.volume, rel=1e-12)
        assert b.area == pytest.approx(single.area, rel=1e-12)
        assert len(b.bottom_outlines) == len(single.bottom_outlines)


def test_runner_joint_batches_equal_one_cluster_at_a_time(monkeypatch):
    """The runner walks batches of clusters jointly; every Building and note is what one call per
    cluster gives, including the count of snap-rounded crossings (a triangle whose sloped edge
    crosses a square's walls at x = 1/3 m, off the 1 mm grid) and a part with no height (left out
    with a note that no shell owns, so that batch goes one cluster at a time)."""
    from cityseam.union import runner

    tri = Footprint("t", "b", np.array([[0.0, 0.0], [3.0, 1.0], [0.0, 1.0]]), [], 0.0, 2.0)
    clusters = []
    for i in range(6):
        dx = 20.0 * i
        parts = [box(dx, 0, dx + 2, 2, fid=f"a{i}"), box(dx + 1, 1, dx + 3, 3, 0, 2, fid=f"b{i}")]
        if i % 2:
            parts.append(Footprint(f"t{i}", "b", tri.shell + [dx + 0.5, 0.4], [], 0.0, 2.0))
        clusters.append(Cluster(f"c{i}", parts))
    flat = Cluster("flat", [box(200, 0, 202, 2, fid="f0"), box(201, 1, 203, 3, 1.0, 1.0, fid="f1")])
    eng = WalkEngine()
    single = [eng.unite_cluster(cl, TOL, {}) for cl in clusters + [flat]]
    assert any("snap-rounded" in n for b in single for n in b.notes)
    assert any("no height" in n for n in single[-1].notes)
    for parts in (7, 1000):  # three clusters per batch, "flat" alone; one batch with "flat" (one at a time)
        monkeypatch.setattr(runner, "BATCH_PARTS", parts)
        got, rep = runner.unite(clusters + [flat], "walk", TOL, {})
        assert rep["failed_clusters"] == [] and rep["fallbacks"] == []
        for b, s in zip(got, single):
            assert (b.bid, b.members, b.notes) == (s.bid, s.members, s.notes)
            assert b.volume == pytest.approx(s.volume, rel=1e-12) and b.area == pytest.approx(s.area, rel=1e-12)
            assert [lp.tolist() for lp in b.bottom_outlines] == [lp.tolist() for lp in s.bottom_outlines]
            assert [p.vertices.tolist() for p in b.polyhedra] == [p.vertices.tolist() for p in s.polyhedra]


# ---- Oklahoma City --------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def okc():
    from conftest import OKC_TOML

    from cityseam import config
    from cityseam.footprints.load import load_footprints
    from cityseam.union.cluster import cluster_footprints

    cfg = config.load(OKC_TOML)
    fps = load_footprints(cfg["footprints"], cfg["project"], TOL).footprints
    return fps, cluster_footprints(fps, TOL)


def test_okc_walk_volume_equals_prism_sum(okc):
    from cityseam.union.runner import unite
    from cityseam.union.solids import prism_volume

    fps, clusters = okc
    buildings, rep = unite(clusters, "walk", TOL, {})
    assert rep["failed_clusters"] == [] and len(buildings) == 155
    total = sum(prism_volume(f) for f in fps)
    assert sum(b.volume for b in buildings) == pytest.approx(total, rel=1e-12)
    for b in buildings:
        assert b.engine == "walk" and len(b.polyhedra) == 1 and len(b.bottom_outlines) == 1
        _check_shells(b)
