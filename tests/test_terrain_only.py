"""Terrain-only sites: a DEM alone (no [footprints]) makes a domain, a surface, a mesh and a case."""
import os
import re

import numpy as np
import pytest

from cityseam import config as config_mod
from cityseam.config import ConfigError
from cityseam.export.openfoam_case import foam_bashrc, foam_run
from cityseam.pipeline import check, run

needs_foam = pytest.mark.skipif(foam_bashrc() is None, reason="OpenFOAM (Debian package openfoam) not installed")

N, DX, BASE, PEAK = 41, 5.0, 10.0, 15.0  # a 200 m square grid: a Gaussian hill 15 m high on a 10 m plain


def write_hill(folder) -> str:
    """An ESRI ASCII grid (no .prj: [terrain] crs gives it) of a Gaussian hill; returns its path."""
    x = (np.arange(N) - (N - 1) / 2) * DX
    X, Y = np.meshgrid(x, x)
    Z = BASE + PEAK * np.exp(-(X ** 2 + Y ** 2) / (2 * 30.0 ** 2))
    path = os.path.join(str(folder), "hill.asc")
    with open(path, "w") as fh:
        fh.write(f"ncols {N}\nnrows {N}\nxllcorner 500000\nyllcorner 4000000\ncellsize {DX}\nNODATA_value -9999\n")
        for row in Z[::-1]:
            fh.write(" ".join(f"{v:.3f}" for v in row) + "\n")
    return path


def hill_config(folder, **domain):
    raw = {
        "project": {"name": "hill", "crs": "EPSG:32631"},
        "terrain": {"dem": write_hill(folder), "crs": "EPSG:32631", "near_edge": 5.0, "max_edge": 20.0},
        "domain": dict({"wind_from": 270.0}, **domain),
        "mesh": {"terrain_size": 10.0, "max_size": 40.0, "formats": ["openfoam"]},
        "case": {"iterations": 20},
        "output": {"dir": str(folder / "out"), "formats": [], "surface_formats": ["vtu"]},
    }
    return config_mod.from_dict(raw, source=str(folder / "hill.toml"), base_dir=str(folder))


def test_a_config_without_footprints_needs_a_dem():
    with pytest.raises(ConfigError, match=r"\[footprints\] path: required .*unless \[terrain\] dem"):
        config_mod.from_dict({"terrain": {"near_edge": 2.0}})


def test_a_dem_alone_is_a_valid_config(tmp_path):
    cfg = hill_config(tmp_path)
    assert cfg.terrain_only()
    summary = check(cfg)
    assert summary["input"] == 0 and summary["frame"]["epsg"] == 32631
    assert summary["ground"]["max"] == pytest.approx(BASE + PEAK, abs=0.01)


@pytest.fixture(scope="module")
def hill_run(tmp_path_factory):
    folder = tmp_path_factory.mktemp("hill")
    return run(hill_config(folder))


def test_the_domain_is_sized_from_the_terrain_relief_around_the_dem(hill_run):
    dom = hill_run.report["domain"]
    relief = PEAK * (1 - np.exp(-2 * 100.0 ** 2 / (2 * 30.0 ** 2)))  # highest cell minus the corner cells
    assert dom["H"] == pytest.approx(relief, abs=0.01)
    # wind from the west: the inlet 5H west of the DEM's west edge, the outlet 15H east of its east edge, 5H
    # on each side (local frame: origin (500000, 4000000), the DEM spans 0 .. 205 m both ways)
    assert dom["bbox"] == pytest.approx([-5 * relief, -5 * relief, 205 + 15 * relief, 205 + 5 * relief], abs=0.05)


def test_terrain_height_sets_the_height_scale(tmp_path):
    from cityseam.pipeline import stage_domain, stage_footprints, tolerances

    cfg = hill_config(tmp_path, terrain_height=40.0)
    spec = stage_domain(cfg, [], stage_footprints(cfg, tolerances(cfg)))
    assert spec.H == 40.0 and spec.distances["outlet"] == pytest.approx(600.0)


def test_the_terrain_only_surface_is_one_terrain_patch_with_one_loop(hill_run):
    surf = hill_run.report["surface"]
    assert surf["buildings"] == 0 and surf["boundary_loops"] == 1
    assert surf["non_manifold_edges"] == 0 and surf["inconsistent_edges"] == 0
    assert hill_run.site.surface.patch_names == ["terrain"]
    V = hill_run.site.surface.vertices
    assert np.allclose(V[:, 2], hill_run.site.ground.sample(V[:, :2]), atol=1e-6)  # every vertex on the ground
    assert V[:, 2].max() > BASE + 0.9 * PEAK  # the hill is there


@needs_foam
def test_the_terrain_only_case_passes_checkmesh_and_simplefoam_runs(hill_run):
    case = os.path.join(hill_run.outdir, "openfoam")
    r = foam_run("./Allrun", case, timeout=600)
    assert r.returncode == 0, r.stdout + open(os.path.join(case, "log.simpleFoam")).read()[-3000:]
    assert "Mesh OK." in open(os.path.join(case, "log.checkMesh")).read()
    log = open(os.path.join(case, "log.simpleFoam")).read()
    assert "End" in log and "FOAM FATAL" not in log
    assert len(re.findall(r"^Time = ", log, flags=re.M)) == 20
    boundary = open(os.path.join(case, "constant", "polyMesh", "boundary")).read()
    assert re.search(r"terrain\s*\{\s*type\s+wall;", boundary)
