"""The surface stage ends, with a correct surface or a clear error (issue 22; FAULTS 10, 12, 14).

The regression runs go through the CLI in a subprocess with a timeout, so a hang fails the test
instead of blocking the suite."""
import json
import os
import subprocess
import sys
import time

import numpy as np
import pytest

from cityseam import config, pipeline
from cityseam.core.geometry import signed_volume
from cityseam.core.model import CitySeamError
from cityseam.core.tolerances import Tolerances
from cityseam.ingest.dem import FlatGround
from cityseam.surface import build_surface, meshing

HERE = os.path.dirname(os.path.abspath(__file__))
REG = os.path.join(HERE, "data", "regressions")
LIB = os.path.join(os.path.dirname(HERE), "lib")
BOX = np.array([[-50.0, -50.0], [50.0, -50.0], [50.0, 50.0], [-50.0, 50.0]])


def _run(tmp_path, name, footprints, dem=None, domain=False, timeout=120):
    """`cityseam run` of a config written to tmp_path: (exit code, stderr, report.json, seconds)."""
    lines = ['[project]', f'name = "{name}"', '[footprints]', f'path = "{os.path.join(REG, footprints)}"',
             'height_field = "H"', '[domain]', f'enabled = {"true" if domain else "false"}',
             '[output]', f'dir = "{tmp_path / "out"}"', 'formats = ["stl"]']
    if dem:
        lines += ['[terrain]', f'dem = "{os.path.join(REG, dem)}"']
    cfg = tmp_path / f"{name}.toml"
    cfg.write_text("\n".join(lines) + "\n")
    env = dict(os.environ, PYTHONPATH=LIB)
    t0 = time.monotonic()
    try:
        p = subprocess.run([sys.executable, "-m", "cityseam", "run", str(cfg)], capture_output=True, text=True,
                           timeout=timeout, env=env, cwd=tmp_path)
    except subprocess.TimeoutExpired:
        pytest.fail(f"{name}: no end after {timeout} s")
    with open(tmp_path / "out" / "report.json") as f:
        report = json.load(f)
    return p.returncode, p.stderr, report, time.monotonic() - t0


def test_four_small_squares_two_overlapping_by_8_mm_give_a_correct_surface_quickly(tmp_path):
    rc, err, report, seconds = _run(tmp_path, "sq", "four_squares_hang.geojson")
    assert rc == 0, err
    s = report["surface"]
    assert report["status"] == "ok"
    assert s["boundary_loops"] == 1 and s["non_manifold_edges"] == 0 and s["inconsistent_edges"] == 0
    assert s["degenerate"] == 0 and s["self_intersections"] == 0
    # the CDT meshed every face: no Netgen fallback, no ear clipping
    assert s["seam"]["fallback_faces"] == 0 and not [n for n in s["notes"] if "CDT rejected" in n]
    assert s["seam"]["collapsed_short_edges"] >= 1
    assert s["timings"]["total"] < 5.0


@pytest.mark.parametrize("domain", [False, True], ids=["no domain", "domain"])
def test_a_cliff_through_buildings_ends_with_an_error_naming_the_place_never_ok(tmp_path, domain):
    rc, err, report, seconds = _run(tmp_path, "cliff", "cliff_buildings.geojson", dem="cliff_dem.asc",
                                    domain=domain)
    assert rc == 1, err
    assert report["status"] == "failed"
    assert "degenerate triangles" in err and "not handed to a volume mesher" in err
    assert "terrain at local (4" in err  # the cliff is at local x = 40 m
    assert "c00001" in err  # the building on the cliff
    # the volume mesher never ran
    assert not os.path.exists(tmp_path / "out" / "cliff.vtu")


def _write_squares(path, squares):
    feats = []
    x0, y0 = 634300.0, 3925400.0
    for (xa, ya, xb, yb), h in squares:
        ring = [[x0 + xa, y0 + ya], [x0 + xa, y0 + yb], [x0 + xb, y0 + yb], [x0 + xb, y0 + ya], [x0 + xa, y0 + ya]]
        feats.append({"type": "Feature", "properties": {"H": h}, "geometry": {"type": "Polygon",
                                                                                "coordinates": [ring]}})
    path.write_text(json.dumps({"type": "FeatureCollection",
                                "crs": {"type": "name", "properties": {"name": "urn:ogc:def:crs:EPSG::26914"}},
                                "features": feats}))


def test_a_step_lower_than_the_collapse_threshold_over_an_overlap_folds_no_face(tmp_path):
    """Two prisms overlapping by 9 mm, the second 12 mm taller: the collapse merges the step down
    onto the lower roof; the taller one's wall must not run out along the roof edge and back."""
    a = ((0.0, 0.0, 2.0, 2.0), 10.0)
    b = ((-1.0, 1.991, 1.5, 4.0), 10.012)
    _write_squares(tmp_path / "two.geojson", [a, b])
    cfg = config.from_dict({"footprints": {"path": str(tmp_path / "two.geojson"), "height_field": "H"},
                            "domain": {"enabled": False}}, source="hand", base_dir=str(tmp_path))
    tol = pipeline.tolerances(cfg)
    fs = pipeline.stage_footprints(cfg, tol)
    buildings, _ = pipeline.stage_buildings(cfg, fs, tol)
    assert len(buildings) == 1
    c = np.concatenate(buildings[0].bottom_outlines)[:, :2].mean(axis=0)
    S, rep = build_surface(buildings, FlatGround(0.0), BOX + c, {"near_edge": 2.0}, {"ground_reference": "min"}, tol)
    assert rep["seam"]["collapsed_short_edges"] >= 1
    assert not [n for n in rep["notes"] if "CDT rejected" in n] and rep["seam"]["fallback_faces"] == 0
    assert rep["boundary_loops"] == 1 and rep["non_manifold_edges"] == 0 and rep["degenerate"] == 0
    # the union's volume, to within the collapsed 9 mm strip and 12 mm step
    exact = 2 * 2 * 10.0 + 2.5 * 2.009 * 10.012 - 1.5 * 0.009 * 10.0
    tri = S.faces[S.patch != 0]
    assert signed_volume(S.vertices, tri) == pytest.approx(exact, abs=0.009 * 1.5 * 10 + 0.012 * 2.5 * 2.009 + 1e-6)


def test_a_netgen_child_that_never_answers_is_killed_in_bounded_time_and_named(tmp_path, monkeypatch):
    """The fallback's time limit holds while the child prints nothing (childjobs.sleeper sleeps)."""
    monkeypatch.setenv("PYTHONPATH", HERE)
    monkeypatch.setattr(meshing, "NETGEN_JOB", "childjobs:sleeper")
    monkeypatch.setattr(meshing, "NETGEN_BASE_S", 1.0)
    monkeypatch.setattr(meshing, "NETGEN_S_PER_TRIANGLE", 0.0)
    from test_stitch import building

    b, _ = building("box", [[0, 0], [10, 0], [10, 5], [0, 5]], 6.0)
    t0 = time.monotonic()
    with pytest.raises(CitySeamError, match=r"terrain meshing failed \(Netgen\).*no result after 1 s"):
        build_surface([b], FlatGround(0.0), BOX, {"near_edge": 2.0, "triangulator": "netgen"},
                      {"ground_reference": "min"}, Tolerances())
    assert time.monotonic() - t0 < 20.0


def test_faces_whose_netgen_child_times_out_are_ear_clipped_and_named(tmp_path, monkeypatch):
    """Every face rejected by the CDT and its Netgen child silent: each face is ear clipped, the
    notes name the building, and the surface is still closed."""
    from cityseam.mesh2d import tri2d

    real = tri2d.mesh_domains_job

    def reject_faces(arrays, params):
        out = real(arrays, params)
        n = len(arrays["pt_off"]) - 1
        if n > 1:  # the faces' part (the terrain is one domain)
            out["info"] = {"failed": [[k, "rejected by the test"] for k in range(n)]}
        return out

    monkeypatch.setattr(tri2d, "mesh_domains_job", reject_faces)
    monkeypatch.setenv("PYTHONPATH", HERE)
    monkeypatch.setattr(meshing, "NETGEN_JOB", "childjobs:sleeper")
    monkeypatch.setattr(meshing, "NETGEN_BASE_S", 1.0)
    monkeypatch.setattr(meshing, "NETGEN_S_PER_TRIANGLE", 0.0)
    from test_stitch import building

    b, _ = building("box", [[0, 0], [10, 0], [10, 5], [0, 5]], 6.0)
    t0 = time.monotonic()
    S, rep = build_surface([b], FlatGround(0.0), BOX, {"near_edge": 2.0}, {"ground_reference": "min"},
                           Tolerances())
    assert time.monotonic() - t0 < 20.0
    assert rep["seam"]["fallback_faces"] == 5  # the roof and 4 walls
    clipped = [n for n in rep["notes"] if "ear clipping used" in n]
    assert len(clipped) == 5 and all("face of building_box at (" in n and "no result after 1 s" in n
                                     for n in clipped)
    assert rep["boundary_loops"] == 1 and rep["non_manifold_edges"] == 0 and rep["degenerate"] == 0
    assert signed_volume(S.vertices, S.faces[S.patch != 0]) == pytest.approx(10 * 5 * 6.0, rel=1e-9)
