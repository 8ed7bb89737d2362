"""Hairline gaps: ground-standing parts closer than snap_gap are snapped together.

Hand cases: two blocks 2 mm apart (snapped: one polygon, area grows by the sliver only), the same
10 cm apart (left alone), a floating part (ignored), the key off; then the stitched surface of the
2 mm pair, which without the snap is left out of the surface; a taller part snapped onto a lower
one (Boston): flush along its wall, and a corner of it pushed in and stitched without needles.
"""
import pytest
import shapely

from cityseam.footprints.load import REASONS, reason_code
from cityseam.footprints.gaps import R_SNAP
from cityseam.core.model import REPAIRED, USED
from cityseam.core.tolerances import Tolerances
from test_wedges import run, stitched_on_flat, union

TOL = Tolerances()


def pair(gap, base_b=0.0):
    """A 10 x 6 block and an 8 x 6 block to its east, ``gap`` m apart (walls parallel)."""
    a = [[0, 0], [10, 0], [10, 6], [0, 6]]
    x = 10 + gap
    b = [[x, 0], [x + 8, 0], [x + 8, 6], [x, 6]]
    return {"A": (a, 9.0, 0.0), "B": (b, 12.0, base_b)}


def test_blocks_2_mm_apart_are_snapped_into_one():
    fs = run(pair(0.002))
    u = union(fs)
    assert u.geom_type == "Polygon"  # joined: no gap left
    # the moved corners reach half the snap distance (25 mm) into the neighbour: the area is the two
    # blocks plus the 2 mm strip at most
    assert 108.0 <= u.area <= 108.0 + 6 * 0.002 + 1e-6
    by = {r.fid: r for r in fs.records}
    assert by["A"].status == REPAIRED and by["B"].status == USED  # the lower one moves
    (reason,) = by["A"].reasons
    assert reason_code(reason) == R_SNAP and R_SNAP in REASONS
    assert "2 vertex(es) moved onto feature B, which was 2.0 mm away at (10.000, 0.000)" in reason
    # the blocks keep their heights; A's moved corners lie half the snap distance inside B's outline
    fa = [f for f in fs.footprints if f.fid == "A"][0]
    assert fa.top == 9.0 and fa.shell[:, 0].max() == pytest.approx(10.002 + 0.025)


def test_a_gap_wider_than_snap_gap_is_left_alone():
    fs = run(pair(0.10))
    assert [r.status for r in fs.records] == [USED, USED]
    assert union(fs).geom_type == "MultiPolygon"


def test_snap_gap_0_turns_it_off_and_floating_parts_are_ignored():
    assert [r.status for r in run(pair(0.002), snap_gap=0.0).records] == [USED, USED]
    assert [r.status for r in run(pair(0.002, base_b=3.0)).records] == [USED, USED]


def test_the_snapped_pair_is_stitched_whole():
    """Without the snap the two blocks are one cluster of two shells with a 2 mm slot between them,
    which the stitch must leave out (no mesher fills the slot); with it they are one shell in one
    watertight surface."""
    got = {}
    for snap in (0.0, 0.05):
        bs, rep = stitched_on_flat(run(pair(0.002), snap_gap=snap), 50.0)
        got[snap] = (sum(len(b.polyhedra) for b in bs), rep["excluded"], rep["qt"]["min"])
    assert got[0.0][0] == 2 and len(got[0.0][1]) == 1 and "narrower than" in got[0.0][1][0]["reason"]
    assert got[0.05][0] == 1 and got[0.05][1] == [] and got[0.05][2] > 0.2
    # the union's volume: 60 m2 x 9 m + 48 m2 x 12 m, plus the 2 mm strip under A's roof (A, the
    # lower, moved: its east corners now lie 3 mm inside B, under B's roof)
    assert bs[0].volume == pytest.approx(60 * 9 + 48 * 12 + 0.002 * 6 * 9, abs=1e-6)


def test_a_corner_off_by_4_mm_next_to_an_overlap_is_snapped():
    """The Cape Town case by hand: B overlaps A's north-east corner, and B's corner (6, 5.004) lies
    4 mm north of A's north edge, leaving a slot of terrain 4 mm wide tapering to the crossing at
    x = 7.92 (a 3 deg sliver). The pair overlaps, yet that corner is snapped into A: the union's
    corner there becomes the crossing of B's west wall with A's north edge, 90 deg."""
    from test_wedges import min_terrain_angle

    a = [[0, 0], [10, 0], [10, 5], [0, 5]]
    b = [[8, 4.9], [14, 4.9], [14, 9], [6, 9], [6, 5.004]]
    polys = {"A": (a, 9.0, 0.0), "B": (b, 12.0, 0.0)}
    off = run(polys, snap_gap=0.0, fill_wedge_angle=0.0)
    assert min_terrain_angle(union(off)) < 5.0
    on = run(polys, fill_wedge_angle=0.0)
    by = {r.fid: r for r in on.records}
    assert by["A"].status == USED and by["B"].status == REPAIRED
    assert "1 vertex(es) moved onto feature A, which was 4.0 mm away at (6.000, 5.004)" in by["B"].reasons[0]
    assert min_terrain_angle(union(on)) == pytest.approx(90.0, abs=0.1)


def test_a_taller_part_along_a_lower_ones_wall_is_snapped_flush_without_a_roof_needle():
    """Boston c01192 by hand: a 14 m part T stands on a 7 m part L along L's south wall, drawn a few
    cm off it: T's south-west corner 30 mm outside L's corner (a terrain gap), T's south-east corner
    37 mm inside L's south wall, so T's south wall runs at 0.19 deg along L's and leaves a needle of
    L's roof between them. Pushed 25 mm into L, T's corner left that needle (Qt 0.000); now T's
    corners outside L and inside it (within snap_gap of L's outline) go onto L's outline exactly and
    T ends flush with L's walls: the union is the two exact rectangles."""
    L = [[0, 0], [30, 0], [30, 20], [0, 20]]
    T = [[-0.03, -0.03], [20, 0.037], [20, 10], [-0.03, 10]]
    fs = run({"L": (L, 7.0, 0.0), "T": (T, 14.0, 0.0)})
    by = {r.fid: r for r in fs.records}
    assert by["T"].status == REPAIRED and by["L"].status == REPAIRED
    assert "3 vertex(es) moved onto feature L, which was 30.0 mm away at (-0.030, 10.000)" in by["T"].reasons[0]
    assert "vertex(es) of feature T snapped onto its outline added to it" in by["L"].reasons[0]
    ft = [f for f in fs.footprints if f.fid == "T"][0]
    assert sorted(map(tuple, ft.shell.tolist())) == [(0, 0), (0, 10), (20, 0), (20, 10)]
    bs, rep = stitched_on_flat(fs, 60.0)  # one boundary loop, manifold, no crossings (before: Qt 0.0015)
    assert len(bs) == 1 and bs[0].volume == pytest.approx(30 * 20 * 7 + 20 * 10 * 7, abs=1e-6)
    assert rep["inconsistent_edges"] == 0 and rep["degenerate"] == 0 and rep["excluded"] == []
    assert rep["qt"]["min"] > 0.2 and rep["qt"]["below_0_1"] == 0


def test_a_taller_parts_corner_snapped_into_a_lower_one_is_stitched_without_needles():
    """Boston c00066/c01385 by hand: the 45 deg corner of a 17.5 m diamond 8 mm north of a 3.5 m
    block's wall. A corner (its edges leave the block's wall) still goes 25 mm into the block, so the
    two overlap (touching at a point would be a non-manifold vertex); it stands on the block's roof
    with two step walls 24 mm wide and 14 m high to the crossings, which at near_edge 2 were meshed
    with needles (32 triangles below Qt 0.1, min 0.037) and are now graded down to their width."""
    L = [[0, 0], [20, 0], [20, 10], [0, 10]]
    T = [[10, 10.008], [15, 15.008], [10, 20.008], [5, 15.008]]
    fs = run({"L": (L, 3.5, 0.0), "T": (T, 17.5, 0.0)})
    ft = [f for f in fs.footprints if f.fid == "T"][0]
    assert ft.shell[:, 1].min() == pytest.approx(10.0 - 0.025, abs=1e-9)
    bs, rep = stitched_on_flat(fs, 40.0, near=2.0)  # Boston's near_edge
    assert len(bs) == 1 and len(bs[0].polyhedra) == 1
    assert rep["inconsistent_edges"] == 0 and rep["degenerate"] == 0 and rep["excluded"] == []
    assert rep["qt"]["min"] > 0.2 and rep["qt"]["below_0_1"] == 0


def test_a_corner_near_a_neighbour_only_across_its_own_tip_is_not_snapped():
    """Boston 269/10218 (c00194) as drawn: T (17.5 m) shares its west wall with L (14 m); its north
    wall ends at a corner 47 mm east of that wall, 13 cm short of the shared north-west corner, so
    T ends in a 20 deg tip. The corner is within snap_gap of L, but the way there runs through T's
    own tip, not across terrain: there is no gap. Put onto L's wall (the taller part's rule), the
    tip became a spike under a grid step wide, and T's roof got a degenerate triangle (Qt 1e-6).
    Now neither moves, and the union is the two exact prisms."""
    T = [[14.611, 8.522], [27.233, 12.325], [26.081, 15.797], [26.43, 16.566], [25.965, 17.8], [24.99, 18.379],
         [24.85, 19.383], [12.797, 15.233], [12.717, 15.346]]
    L = [[12.717, 15.346], [12.077, 16.139], [4.25, 12.886], [6.556, 6.052], [8.134, 6.569], [8.67, 4.889],
         [14.99, 7.179], [14.611, 8.522]]
    fs = run({"L": (L, 14.0, 0.0), "T": (T, 17.5, 0.0)})
    assert [(r.fid, r.status, r.reasons) for r in fs.records] == [("L", USED, []), ("T", USED, [])]
    bs, rep = stitched_on_flat(fs, 60.0, near=2.0)  # Boston's near_edge
    t, lo = shapely.Polygon(T), shapely.Polygon(L)
    assert len(bs) == 1 and bs[0].volume == pytest.approx(t.area * 17.5 + lo.difference(t).area * 14.0, abs=1e-6)
    assert rep["inconsistent_edges"] == 0 and rep["degenerate"] == 0 and rep["excluded"] == []
    assert rep["qt"]["min"] > 0.2 and rep["qt"]["below_0_1"] == 0


def test_a_sharp_tip_of_a_taller_part_along_a_lower_ones_wall_is_cut_off():
    """Boston 253/2897 (c00186) as drawn: T (17.5 m) shares a wall with L (14 m) and ends in a 1.06 deg
    tip along it, 24 mm wide at T's corner 1.3 m from the tip. Put onto L's wall, the tip was a
    spike under a grid step wide (degenerate roof triangles, Qt 3e-6); left as it is (the way to L
    runs across T's own tip, no gap) it is a roof needle (4 triangles below Qt 0.1, min 0.02). A tip
    sharper than fill_wedge_angle is cut off: the corner goes onto L's wall (added to L's outline)
    and the tip's vertex is dropped; both records say so."""
    T = [[12.546, 14.276], [19.892, 4.542], [20.144, 4.758], [21.183, 3.399], [26.906, 8.259], [18.986, 18.119],
         [16.466, 16.18], [14.737, 16.223], [13.556, 15.14], [13.345, 13.257]]
    L = [[19.892, 4.542], [12.546, 14.276], [12.466, 14.389], [6.828, 9.638], [14.841, 0.22]]
    fs = run({"L": (L, 14.0, 0.0), "T": (T, 17.5, 0.0)})
    by = {r.fid: r for r in fs.records}
    assert by["T"].status == REPAIRED and by["L"].status == REPAIRED
    assert "1 vertex(es) moved onto feature L, which was 23.9 mm away at (13.345, 13.257)" in by["T"].reasons[0]
    assert "its 1.06 deg tip along feature L's outline at (12.546, 14.276) (local frame) cut off" in by["T"].reasons[1]
    assert "vertex(es) of feature T snapped onto its outline added to it" in by["L"].reasons[0]
    ft, fl = ({f.fid: f for f in fs.footprints}[k] for k in "TL")
    assert [12.546, 14.276] not in ft.shell.tolist() and [13.326, 13.243] in ft.shell.tolist()
    assert [13.326, 13.243] in fl.shell.tolist()
    bs, rep = stitched_on_flat(fs, 60.0, near=2.0)  # Boston's near_edge
    t, lo = shapely.Polygon(ft.shell), shapely.Polygon(fl.shell)
    assert len(bs) == 1 and bs[0].volume == pytest.approx(t.area * 17.5 + lo.difference(t).area * 14.0, abs=1e-6)
    assert rep["inconsistent_edges"] == 0 and rep["degenerate"] == 0 and rep["excluded"] == []
    assert rep["qt"]["min"] > 0.2 and rep["qt"]["below_0_1"] == 0
