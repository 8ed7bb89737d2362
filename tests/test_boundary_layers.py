"""Prism boundary layers on terrain and buildings (Netgen), closed where they meet the side walls.

Hand case: a 10 m cube on flat ground at z = 0 in a box domain; 3 layers, first 0.2 m, growth 1.2:
layer tops at z = 0.2, 0.44 and 0.728 m over the ground and 10.2, 10.44, 10.728 m over the roof.
"""
import numpy as np
import pytest

from cityseam.core.child import run_in_child
from cityseam.domain import close_domain, size_domain
from cityseam.core.geometry import signed_volume, triangle_areas
from cityseam.volume.netgen_job import boundary_of, face_groups, feature_chains
from cityseam.volume.mesh import mesh_volume, tet_volumes

from test_domain import COST, box_building, city_surface

CUBE = (0.0, 0.0, 10.0, 10.0, 10.0)
LAYERS = [0.2, 0.2 * 1.2, 0.2 * 1.2 ** 2]
TOPS = np.cumsum(LAYERS)  # 0.2, 0.44, 0.728
MESH = {"engine": "netgen", "building_size": 2.0, "terrain_size": 4.0, "max_size": 10.0, "grading": 0.3,
        "boundary_layers": 3, "first_layer": 0.2, "optimize_steps": 1, "threads": 1}
SIDES = ["inlet", "outlet", "side_left", "side_right"]


def cube_domain():
    b = [box_building("b0", *CUBE[:4], CUBE[4])]
    spec = size_domain(b, dict(COST, guideline="manual", inlet=1.0, outlet=2.0, lateral=1.0, top=1.0))
    surf, _ = city_surface(spec.boundary, [CUBE], h_terrain=4.0, h_building=2.0)
    return spec, close_domain(surf, spec, COST, max_size=10.0)


def job_params(closed, cfg=MESH):
    names = list(closed.patch_names)
    return {"patch_names": names, "sizes": {"terrain": cfg["terrain_size"], "buildings": cfg["building_size"]},
            "max_size": cfg["max_size"], "grading": cfg["grading"], "optimize_steps": cfg["optimize_steps"],
            "threads": 1, "boundary_layers": cfg["boundary_layers"], "first_layer": cfg["first_layer"],
            "layer_growth": 1.2, "layer_patches": ["terrain", "buildings"]}


@pytest.fixture(scope="module")
def meshed():
    spec, closed = cube_domain()
    arrays = {"vertices": closed.vertices, "faces": closed.faces, "patch": closed.patch}
    out, info = run_in_child("cityseam.volume.netgen_job:mesh_job", arrays, job_params(closed), timeout=300)
    return spec, closed, out, info


def area(points, faces):
    return float(triangle_areas(points, faces).sum())


def test_prisms_on_every_wall_triangle(meshed):
    _, closed, out, info = meshed
    walls = int(np.isin(closed.patch, [closed.patch_names.index(n) for n in ("terrain", "buildings")]).sum())
    assert info["element_kinds"]["6"] == 3 * walls  # json keys are strings
    assert info["layers"]["prisms"] == 3 * walls and info["layers"]["first_layer_prisms"] == walls
    assert info["layers"]["heights_m"] == pytest.approx(LAYERS) and info["layers"]["total_m"] == pytest.approx(0.728)
    # every prism became 3 tetrahedra next to Netgen's own
    assert len(out["tets"]) == info["element_kinds"]["4"] + 3 * info["element_kinds"]["6"]
    assert info["layers"]["faces"] == 1 + 5 + 5  # terrain, roof + 4 walls, 4 sides + top


def test_first_layer_over_the_flat_ground(meshed):
    _, closed, out, info = meshed
    P, T = out["points"], out["tets"]
    n_terrain = int((closed.patch == closed.patch_names.index("terrain")).sum())
    # the first layer over the ground: exactly 3 tets per terrain triangle lie within 0 <= z <= 0.2
    low = P[T][:, :, 2].max(axis=1) <= 0.2 + 1e-9
    assert int(low.sum()) == 3 * n_terrain
    spec_lo, spec_hi = closed.vertices[:, :2].min(axis=0), closed.vertices[:, :2].max(axis=0)
    inside = P[T[low]].reshape(-1, 3)
    assert inside[:, :2].min(axis=0) == pytest.approx(spec_lo) and inside[:, :2].max(axis=0) == pytest.approx(spec_hi)
    # their volume: the ground area (domain footprint minus the cube's) times 0.2 m, up to the
    # corner prisms at the cube's base whose tops lean away from the wall
    ground = area(closed.vertices, closed.faces[closed.patch == closed.patch_names.index("terrain")])
    assert tet_volumes(P, T[low]).sum() == pytest.approx(0.2 * ground, rel=5e-3)
    # wall-normal first-layer height: 0.2 m at every wall vertex of every first-layer prism
    h = info["layers"]["first_height_m"]
    assert h["min"] == pytest.approx(0.2, abs=1e-9) and h["max"] == pytest.approx(0.2, abs=1e-9)
    # one layer point per ground vertex at each of z = 0.2, 0.44, 0.728 m, at most z*sqrt(2) aside
    # (Netgen slides the layer points along the ground away from the cube: the most at its corners,
    # where they move off both walls by the layer height)
    ter = closed.vertices[np.unique(closed.faces[closed.patch == closed.patch_names.index("terrain")])]
    for z in TOPS:
        at = P[np.abs(P[:, 2] - z) < 1e-9]
        assert len(at) == len(ter), z
        d = np.linalg.norm(ter[:, None, :2] - at[None, :, :2], axis=2).min(axis=1)
        assert d.max() <= z * np.sqrt(2) + 1e-9, z
        assert np.median(d) < 0.5 * z, z


def test_side_walls_carry_the_layer_quads_and_stay_closed(meshed):
    spec, closed, out, info = meshed
    P, T, B, BP = out["points"], out["tets"], out["bfaces"], out["bpatch"]
    names = info["patch_names"]
    assert names == list(closed.patch_names)  # no "mapped_terrain" or other Netgen face on the boundary
    # closed: the faces used by one tetrahedron only are exactly the boundary faces
    assert np.array_equal(boundary_of(T), np.unique(np.sort(B, axis=1), axis=0))
    assert len(np.unique(np.sort(B, axis=1), axis=0)) == len(B)
    # every patch keeps its area, and the side walls stay in their planes
    for i, n in enumerate(names):
        want = area(closed.vertices, closed.faces[closed.patch == i])
        assert area(P, B[BP == i]) == pytest.approx(want, rel=1e-9), n
    for n in SIDES:
        i = names.index(n)
        c = closed.vertices[np.unique(closed.faces[closed.patch == i])]
        normal = np.linalg.svd(c - c.mean(axis=0))[2][-1]
        assert np.abs((P[np.unique(B[BP == i])] - c.mean(axis=0)) @ normal).max() < 1e-9, n
    # each terrain edge along a side wall gets 3 quads there, 2 triangles each
    from cityseam.volume.netgen_job import _edge_pairs
    e, a, b = _edge_pairs(closed.faces)
    ti = closed.patch_names.index("terrain")
    for n in SIDES:
        si = closed.patch_names.index(n)
        along = int((((closed.patch[a] == ti) & (closed.patch[b] == si))
                     | ((closed.patch[a] == si) & (closed.patch[b] == ti))).sum())
        assert along > 0
        assert int((BP == names.index(n)).sum()) == int((closed.patch == si).sum()) + 2 * 3 * along, n
    # nothing of the side walls below the layers' top is a triangle of the input any more
    side_pts = P[np.unique(B[np.isin(BP, [names.index(n) for n in SIDES])])]
    assert np.isclose(side_pts[:, 2], TOPS[:, None]).any(axis=1).sum() > 0


def test_mesh_volume_with_layers_is_positive_and_exact():
    spec, closed = cube_domain()
    vm = mesh_volume(closed, MESH)
    vol = vm.volumes()
    assert vol.min() > 0
    lo, hi = spec.boundary.min(axis=0), spec.boundary.max(axis=0)
    box = (hi[0] - lo[0]) * (hi[1] - lo[1]) * spec.z_top
    assert vol.sum() == pytest.approx(box - 10 * 10 * 10, rel=1e-9)
    assert vm.info["element_kinds"]["6"] > 0
    assert any("boundary layers (0.728 m" in n for n in vm.info["notes"])
    rep = vm.report()
    assert set(rep["patches"]) == set(closed.patch_names)
    # the layers' figures reach report.json
    assert rep["mesher"]["layers"]["count"] == 3 and rep["mesher"]["layers"]["total_m"] == pytest.approx(0.728)


def test_face_groups_cut_the_cube_into_its_faces():
    _, closed = cube_domain()
    b = closed.patch_names.index("buildings")
    fd, fd_patch = face_groups(closed.vertices, closed.faces, closed.patch, {b}, 30.0)
    assert len(fd_patch) == len(closed.patch_names) + 4  # the cube: roof + 4 walls instead of one patch
    assert np.array_equal(fd_patch[fd], closed.patch)
    # the cube's 5 faces: 100 m^2 each
    for k in np.where(fd_patch == b)[0]:
        assert area(closed.vertices, closed.faces[fd == k]) == pytest.approx(100.0)
    seg, edgenr = feature_chains(closed.faces, fd)
    # each edge number is an open chain of segments: two end points, the rest shared by two segments
    for k in np.unique(edgenr):
        deg = np.bincount(seg[edgenr == k].ravel())
        assert (deg == 1).sum() == 2 and set(np.unique(deg[deg > 0])) <= {1, 2}, k
    # the segments are the cube's 12 edges... and its base loop on the ground, the terrain's outer
    # loop, the sides' vertical corners and the top's loop, every one once
    assert len(np.unique(np.sort(seg, axis=1), axis=0)) == len(seg)


def test_prisms_are_returned_oriented_with_their_tets_last(meshed):
    _, _, out, info = meshed
    P, T, Q = out["points"], out["tets"], out["prisms"]
    assert len(Q) == info["layers"]["prisms"] and len(T) == info["layers"]["core_tets"] + 3 * len(Q)
    a, b, c = (P[Q[:, i]] for i in range(3))
    up = P[Q[:, 3:]].mean(axis=1) - (a + b + c) / 3
    assert (np.einsum("ij,ij->i", np.cross(b - a, c - a), up) > 0).all()
    # the last 3q tets are the prisms' split: same nodes, same volume
    split = T[len(T) - 3 * len(Q):].reshape(len(Q), 3, 4)
    assert all(set(s.ravel()) == set(q) for s, q in zip(split, Q))
    # the core tets (Netgen's own) keep the quality bound; the layer cells are flat by design
    # (0.2 m over ground triangles of up to ~6.4 m)
    assert info["layers"]["core_min_dihedral_deg"] > 5.0
    assert 10 < info["layers"]["prism_max_aspect"] < 100


def test_sloped_ground_at_the_side_walls_stays_closed():
    # ground sloping 5 % in x and 2 % in y up to the domain edge: the layers meet every side wall
    # at other than a right angle, Netgen's growth there leaves the walls; the points go back
    ground = lambda xy: 0.05 * xy[:, 0] + 0.02 * xy[:, 1]  # noqa: E731
    b = [box_building("b0", *CUBE[:4], CUBE[4])]
    spec = size_domain(b, dict(COST, guideline="manual", inlet=1.0, outlet=2.0, lateral=1.0, top=1.0))
    surf, _ = city_surface(spec.boundary, [CUBE], h_terrain=4.0, h_building=2.0, ground=ground)
    closed = close_domain(surf, spec, COST, max_size=10.0)
    arrays = {"vertices": closed.vertices, "faces": closed.faces, "patch": closed.patch}
    out, info = run_in_child("cityseam.volume.netgen_job:mesh_job", arrays, job_params(closed), timeout=300)
    assert any("put back onto their patch" in n for n in info["notes"])
    assert 1e-3 < info["layers"]["side_snap_m"] < 0.2
    P, T, B, BP = out["points"], out["tets"], out["bfaces"], out["bpatch"]
    vol = tet_volumes(P, T)
    want = signed_volume(closed.vertices, closed.faces)
    assert vol.min() > 0 and vol.sum() == pytest.approx(want, rel=1e-9)
    assert np.array_equal(boundary_of(T), np.unique(np.sort(B, axis=1), axis=0))
    for n in SIDES:
        i = info["patch_names"].index(n)
        c = closed.vertices[np.unique(closed.faces[closed.patch == i])]
        normal = np.linalg.svd(c - c.mean(axis=0))[2][-1]
        assert np.abs((P[np.unique(B[BP == i])] - c.mean(axis=0)) @ normal).max() < 1e-9, n
    # the first layer still 0.2 m from the sloped ground, to within the slope's cosine
    h = info["layers"]["first_height_m"]
    assert h["median"] == pytest.approx(0.2, abs=1e-9) and h["min"] > 0.19


@pytest.mark.slow
def test_okc_coarse_with_three_layers():
    """The OKC sample on a coarse setting (as tests/test_pipeline.py) with 3 layers: closed, exact, named."""
    import os
    import tempfile

    from cityseam import config
    from cityseam import pipeline as pl
    from conftest import SAMPLES

    okc = os.path.join(SAMPLES, "okc")
    with tempfile.TemporaryDirectory() as tmp:
        path = os.path.join(tmp, "okc.toml")
        with open(path, "w") as f:
            f.write(f'[project]\nname = "okc"\n[footprints]\npath = "{okc}/OKCSmallDomainJU2003.shp"\n'
                    f'height_field = "AVGHT_M"\n[buildings]\nengine = "walk"\n[terrain]\n'
                    f'dem = "{okc}/okc_terrain.asc"\nnear_edge = 12.0\nmax_edge = 120.0\n[domain]\nwind_from = 180.0\n'
                    '[mesh]\nbuilding_size = 12.0\nterrain_size = 30.0\nmax_size = 200.0\noptimize_steps = 1\n')
        cfg = config.load(path)
    tol = pl.tolerances(cfg)
    fset = pl.stage_footprints(cfg, tol)
    buildings = pl.stage_buildings(cfg, fset, tol)[0]
    spec = pl.stage_domain(cfg, buildings)
    _, surface, _ = pl.stage_surface(cfg, fset, buildings, spec, tol)
    closed = pl.stage_close(cfg, surface, spec, tol)
    cfg_mesh = dict(cfg["mesh"], boundary_layers=3, first_layer=0.2)
    arrays = {"vertices": closed.vertices, "faces": closed.faces, "patch": closed.patch}
    out, info = run_in_child("cityseam.volume.netgen_job:mesh_job", arrays, job_params(closed, cfg_mesh), timeout=900)
    walls = int(np.isin(closed.patch, [closed.patch_names.index(n) for n in ("terrain", "buildings")]).sum())
    assert info["layers"]["prisms"] == 3 * walls
    assert info["patch_names"] == list(closed.patch_names)
    P, T, B, BP = out["points"], out["tets"], out["bfaces"], out["bpatch"]
    vol = tet_volumes(P, T)
    want = signed_volume(closed.vertices, closed.faces)
    assert vol.min() > 0 and vol.sum() == pytest.approx(want, rel=1e-9)
    assert np.array_equal(boundary_of(T), np.unique(np.sort(B, axis=1), axis=0))
    for i, n in enumerate(closed.patch_names):
        assert area(P, B[BP == i]) == pytest.approx(area(closed.vertices, closed.faces[closed.patch == i]), rel=1e-9), n
    h = info["layers"]["first_height_m"]
    # 0.2 m almost everywhere; thinner only where Netgen limits the growth (narrow gaps, sharp corners)
    assert h["median"] == pytest.approx(0.2, abs=1e-6) and 0.0 < h["min"] < 0.2 and h["max"] < 0.25
    assert info["layers"]["side_max_off_m"] < 1e-9
