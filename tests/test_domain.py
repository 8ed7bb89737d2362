"""Domain sizing, the flat edge ring and closing the domain, on hand cases with answers computed on paper."""
import math

import numpy as np
import pytest
from scipy.spatial import Delaunay

from cityseam.domain import close_domain, ease_ground, patch_areas, patch_type, size_domain, verify_closed
from cityseam.domain.close import hex_grid
from cityseam.core.geometry import (is_consistently_oriented, is_watertight, ring_area, signed_volume)
from cityseam.core.model import Building, CitySeamError, Polyhedron, Surface

COST = {"guideline": "cost732", "wind_from": 270.0, "shape": "rectangle", "inlet": 5.0, "outlet": 15.0,
        "lateral": 5.0, "top": 5.0, "max_blockage": 0.03, "flat_margin": 0.0, "patch_per_building": False}


# ----------------------------------------------------------------------------------------------
# fixtures: box buildings on a terrain that ends on the domain boundary (shared by the mesh tests)

def box_building(bid, x0, y0, x1, y1, height, base=0.0):
    v = np.array([[x0, y0, base], [x1, y0, base], [x1, y1, base], [x0, y1, base],
                  [x0, y0, height], [x1, y0, height], [x1, y1, height], [x0, y1, height]], float)
    loops = [[0, 3, 2, 1], [4, 5, 6, 7], [0, 1, 5, 4], [1, 2, 6, 5], [2, 3, 7, 6], [3, 0, 4, 7]]
    poly = Polyhedron(v, [[np.array(lp)] for lp in loops])
    return Building(bid=bid, members=[bid], polyhedra=[poly], volume=(x1 - x0) * (y1 - y0) * (height - base),
                    area=(x1 - x0) * (y1 - y0), engine="test")


def _densify(ring, h):
    out = []
    for i in range(len(ring)):
        p, q = ring[i], ring[(i + 1) % len(ring)]
        n = max(1, int(math.ceil(np.linalg.norm(q - p) / h)))
        out.append(p + np.outer(np.arange(n) / n, q - p))
    return np.concatenate(out)


def city_surface(boundary, boxes, h_terrain=10.0, h_building=2.0, ground=None):
    """A seamless test surface: terrain over the convex ``boundary`` with box buildings on it.

    boxes: list of (x0, y0, x1, y1, height above the ground). ground: f(xy (n,2)) -> z (n,) or None
    (flat at 0). Terrain normals point up, building normals out of the buildings. Returns
    (Surface, buildings). Only the outer loop along ``boundary`` is open.
    """
    import shapely

    ground = ground or (lambda xy: np.zeros(len(xy)))
    bnd = _densify(np.asarray(boundary, float), h_terrain)
    foots = [_densify(np.array([[b[0], b[1]], [b[2], b[1]], [b[2], b[3]], [b[0], b[3]]]), h_building) for b in boxes]
    lattice = hex_grid(np.asarray(boundary, float), h_terrain)
    if boxes:
        holes = shapely.union_all([shapely.box(*b[:4]) for b in boxes])
        dist = shapely.distance(holes, shapely.points(lattice))
        lattice = lattice[dist > 0.8 * h_terrain]
    pts2 = np.vstack([bnd] + foots + [lattice])
    tri = Delaunay(pts2).simplices
    cen = pts2[tri].mean(axis=1)
    keep = np.ones(len(tri), bool)
    for b in boxes:
        keep &= ~((cen[:, 0] > b[0]) & (cen[:, 0] < b[2]) & (cen[:, 1] > b[1]) & (cen[:, 1] < b[3]))
    tri = tri[keep]
    V = [np.column_stack([pts2, ground(pts2)])]
    nv = len(pts2)
    faces, patch, names = [tri], [np.zeros(len(tri), np.int64)], ["terrain"]
    offset = len(bnd)
    buildings = []
    for bi, (b, foot) in enumerate(zip(boxes, foots)):
        ids0 = np.arange(offset, offset + len(foot))
        offset += len(foot)
        zg = ground(foot)
        ztop = zg.min() + b[4]
        nrow = max(1, int(math.ceil(b[4] / h_building)))
        rows = [ids0]
        for r in range(1, nrow + 1):
            t = r / nrow
            V.append(np.column_stack([foot, zg + (ztop - zg) * t]))
            rows.append(np.arange(nv, nv + len(foot)))
            nv += len(foot)
        wall = []
        for r in range(nrow):
            a, c = rows[r], rows[r + 1]
            for i in range(len(foot)):
                j = (i + 1) % len(foot)
                wall += [[a[i], a[j], c[j]], [a[i], c[j], c[i]]]
        roof_in = hex_grid(np.array([[b[0], b[1]], [b[2], b[1]], [b[2], b[3]], [b[0], b[3]]]), h_building)
        V.append(np.column_stack([roof_in, np.full(len(roof_in), ztop)]))
        roof_ids = np.concatenate([rows[-1], np.arange(nv, nv + len(roof_in))])
        nv += len(roof_in)
        rp = np.vstack([foot, roof_in])
        rt = roof_ids[Delaunay(rp).simplices]
        allv = np.vstack(V)
        nz = np.cross(allv[rt[:, 1]] - allv[rt[:, 0]], allv[rt[:, 2]] - allv[rt[:, 0]])[:, 2]
        rt[nz < 0] = rt[nz < 0][:, ::-1]
        names.append(f"building_b{bi}")
        f = np.vstack([np.array(wall), rt])
        faces.append(f)
        patch.append(np.full(len(f), len(names) - 1))
        buildings.append(box_building(f"b{bi}", *b[:4], ztop, zg.min()))
    V = np.vstack(V)
    F = np.vstack(faces).astype(np.int64)
    # terrain up, buildings outward: walls built CCW seen from outside as the footprint is CCW
    s = Surface(V, F, np.concatenate(patch), names)
    return s, buildings


# ----------------------------------------------------------------------------------------------
# sizing

def test_cost732_rectangle_distances_and_blockage():
    b = [box_building("a", 0, 0, 10, 20, 30)]
    spec = size_domain(b, COST)
    assert spec.H == 30
    # wind from the west blows towards +x: inlet at x = -5H, outlet at 10 + 15H, sides at y = -5H, 20 + 5H
    lo, hi = spec.boundary.min(axis=0), spec.boundary.max(axis=0)
    assert np.allclose([lo[0], lo[1], hi[0], hi[1]], [-150, -150, 460, 170])
    assert ring_area(spec.boundary) > 0
    mid = {p: (spec.boundary[i] + spec.boundary[(i + 1) % 4]) / 2 for i, p in enumerate(spec.edge_patch)}
    assert np.allclose(mid["inlet"], [-150, 10]) and np.allclose(mid["outlet"], [460, 10])
    assert np.allclose(mid["side_left"], [155, 170]) and np.allclose(mid["side_right"], [155, -150])
    assert spec.top_clearance == pytest.approx(150)
    # frontal area 20 x 30 over an inlet 320 wide and 30 + 150 high
    assert spec.blockage["frontal_area_m2"] == pytest.approx(600)
    assert spec.blockage["initial"] == pytest.approx(600 / (320 * 180))
    assert not spec.blockage["enlarged"]
    rep = spec.report()
    assert rep["blockage"]["final"] == pytest.approx(rep["blockage"]["initial"])


def test_wind_from_north_puts_the_inlet_north():
    b = [box_building("a", 0, 0, 10, 20, 30)]
    spec = size_domain(b, dict(COST, wind_from=0.0))
    mid = {p: (spec.boundary[i] + spec.boundary[(i + 1) % 4]) / 2 for i, p in enumerate(spec.edge_patch)}
    assert mid["inlet"][1] == pytest.approx(20 + 150)
    assert mid["outlet"][1] == pytest.approx(-450)
    # looking south (downwind), the left hand is east
    assert mid["side_left"][0] == pytest.approx(10 + 150)
    # frontal area now seen along y: 10 x 30
    assert spec.blockage["frontal_area_m2"] == pytest.approx(300)


def test_aij_outlet_and_oblique_wind():
    b = [box_building("a", 0, 0, 10, 10, 20)]
    spec = size_domain(b, dict(COST, guideline="aij", wind_from=225.0))  # from the south-west
    w = spec.wind
    assert np.allclose(w, [math.sqrt(0.5), math.sqrt(0.5)])
    along = spec.boundary @ w
    ext = np.array([[0, 0], [10, 0], [10, 10], [0, 10]]) @ w
    assert along.max() - ext.max() == pytest.approx(10 * 20)
    assert ext.min() - along.min() == pytest.approx(5 * 20)
    # frontal width of a square seen diagonally: its diagonal
    assert spec.blockage["frontal_area_m2"] == pytest.approx(10 * math.sqrt(2) * 20)


def test_blockage_above_the_limit_enlarges_the_domain():
    b = [box_building("a", 0, 0, 10, 20, 30)]
    cfg = dict(COST, guideline="manual", inlet=1.0, outlet=2.0, lateral=0.5, top=0.5)
    spec = size_domain(b, cfg)
    assert spec.blockage["initial"] == pytest.approx(600 / (50 * 45))
    assert spec.blockage["enlarged"]
    assert spec.blockage["final"] == pytest.approx(0.03, rel=1e-6)
    width = np.ptp(spec.boundary[:, 1])
    assert 600 / (width * (30 + spec.top_clearance)) == pytest.approx(0.03, rel=1e-6)


def test_manual_distances_of_zero_name_the_distances_not_the_flat_margin():
    b = [box_building("a", 0, 0, 10, 20, 30)]
    with pytest.raises(CitySeamError) as err:
        size_domain(b, dict(COST, guideline="manual", inlet=0.0, outlet=0.0, lateral=5.0, top=5.0))
    assert "inlet = 0.0, outlet = 0.0" in str(err.value) and "flat_margin" not in str(err.value)


def test_round_domain_keeps_the_largest_distance_in_every_direction():
    b = [box_building("a", 0, 0, 10, 20, 30)]
    spec = size_domain(b, dict(COST, shape="round"))
    assert len(spec.boundary) == 128 and set(spec.edge_patch) == {"sides"}
    assert ring_area(spec.boundary) > 0
    r_b = math.hypot(5, 10)
    radius = r_b + 15 * 30
    c = np.array(spec.center)
    assert np.allclose(c, [5, 10])
    mids = (spec.boundary + np.roll(spec.boundary, -1, axis=0)) / 2
    assert np.allclose(np.linalg.norm(mids - c, axis=1), radius)
    assert spec.patch_names == ["sides", "top"]
    assert patch_type("sides") == "patch" and patch_type("building_7") == "wall"


def test_no_buildings_is_an_error():
    with pytest.raises(CitySeamError, match="no building"):
        size_domain([], COST)


# ----------------------------------------------------------------------------------------------
# closing

def _small_spec(cfg=None):
    b = [box_building("a", 0, 0, 10, 20, 12)]
    cfg = dict(COST, guideline="manual", inlet=3.0, outlet=5.0, lateral=5.0, top=5.0, **(cfg or {}))
    return size_domain(b, cfg)


def test_close_flat_domain_areas_and_volume():
    spec = _small_spec()
    surf, _ = city_surface(spec.boundary, [(0, 0, 10, 20, 12)], h_terrain=8.0, h_building=2.0)
    closed = close_domain(surf, spec, COST, max_size=20.0)
    assert is_watertight(closed.faces) and is_consistently_oriented(closed.faces)
    assert not spec.blockage["enlarged"]
    assert spec.z_top == pytest.approx(12 + 60)
    areas = patch_areas(closed)
    lo, hi = spec.boundary.min(axis=0), spec.boundary.max(axis=0)
    Lx, Ly = hi - lo
    assert set(closed.patch_names) == {"terrain", "buildings", "inlet", "outlet", "side_left", "side_right", "top"}
    assert areas["top"] == pytest.approx(Lx * Ly, rel=1e-9)
    assert areas["terrain"] == pytest.approx(Lx * Ly - 200, rel=1e-9)
    assert areas["inlet"] == pytest.approx(Ly * 72, rel=1e-9)
    assert areas["side_left"] == pytest.approx(Lx * 72, rel=1e-9)
    assert areas["buildings"] == pytest.approx(200 + 2 * (10 + 20) * 12, rel=1e-9)
    assert signed_volume(closed.vertices, closed.faces) == pytest.approx(Lx * Ly * 72 - 200 * 12, rel=1e-9)
    # the input faced into the fluid; the closed boundary faces out of it
    assert verify_closed(closed) > 0


def test_close_round_domain_on_sloped_eased_terrain():
    spec = _small_spec({"shape": "round"})

    class Slope:
        def sample(self, xy):
            xy = np.asarray(xy, float)
            return 0.05 * xy[:, 0] + 0.02 * xy[:, 1]

    g = ease_ground(Slope(), spec)
    # the ring is flat at z_flat within flat_margin of the edge, and untouched near the buildings
    edge = spec.boundary
    assert np.allclose(g.sample(edge), spec.z_flat)
    assert g.sample(np.array([[5.0, 10.0]]))[0] == pytest.approx(0.05 * 5 + 0.02 * 10)
    surf, _ = city_surface(spec.boundary, [(0, 0, 10, 20, 12)], h_terrain=8.0, h_building=2.0, ground=g.sample)
    closed = close_domain(surf, spec, dict(COST, patch_per_building=True), max_size=20.0)
    assert "building_b0" in closed.patch_names and "sides" in closed.patch_names
    areas = patch_areas(closed)
    assert areas["top"] == pytest.approx(ring_area(spec.boundary), rel=1e-9)
    # sides: perimeter x (z_top - z_flat), since the edge is flat
    perim = np.sum(np.linalg.norm(np.roll(edge, -1, axis=0) - edge, axis=1))
    assert areas["sides"] == pytest.approx(perim * (spec.z_top - spec.z_flat), rel=1e-9)
    vol = verify_closed(closed)
    assert vol > 0


def test_surface_not_reaching_the_domain_corners_is_rejected():
    spec = _small_spec()
    small = spec.boundary * 0.9 + spec.boundary.mean(axis=0) * 0.1
    surf, _ = city_surface(small, [(0, 0, 10, 20, 12)], h_terrain=8.0)
    with pytest.raises(CitySeamError, match="domain boundary"):
        close_domain(surf, spec, COST)


def test_surface_with_a_hole_is_rejected():
    spec = _small_spec()
    surf, _ = city_surface(spec.boundary, [(0, 0, 10, 20, 12)], h_terrain=8.0)
    # drop one interior roof triangle: a second open loop
    roof = np.where(surf.patch == 1)[0][-1]
    keep = np.ones(len(surf.faces), bool)
    keep[roof] = False
    holed = Surface(surf.vertices, surf.faces[keep], surf.patch[keep], surf.patch_names)
    with pytest.raises(CitySeamError, match="more than one open boundary"):
        close_domain(holed, spec, COST)
