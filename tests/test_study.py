"""Wind studies: a case per direction from one round mesh, the climate, the comfort classes, OKC end to end."""
import math
import os
import re
from types import SimpleNamespace

import numpy as np
import pytest

from cityseam.core.model import CitySeamError, Frame
from cityseam.export.openfoam_case import allrun, foam_bashrc
from cityseam.study.cases import case_name, inflow_faces, study_directions, write_study
from cityseam.study.climate import LAWSON_LDDC, comfort_classes, exceedance, read_climate, sector_directions
from cityseam.study.comfort import Grid, raster_triangles
from cityseam.study.solve import parse_log

needs_foam = pytest.mark.skipif(foam_bashrc() is None, reason="OpenFOAM (Debian package openfoam) not installed")


def _climate(tmp_path, rows, header="direction,frequency,c,k"):
    p = tmp_path / "climate.csv"
    p.write_text("# a test climate\n" + header + "\n" + "\n".join(",".join(str(v) for v in r) for r in rows) + "\n")
    return read_climate(str(p))


# ---------------------------------------------------------------- directions and cases

def test_sectors_give_equal_directions_and_case_names_carry_the_degrees():
    assert study_directions({"directions": [], "sectors": 12}) == [30.0 * i for i in range(12)]
    assert study_directions({"directions": [270.0, 90.0], "sectors": 0}) == [90.0, 270.0]
    assert study_directions({"directions": [], "sectors": 0}) == []
    assert [case_name(d) for d in (0.0, 30.0, 337.5)] == ["dir_000", "dir_030", "dir_337p5"]


def _round_side(n=128, r=100.0, z0=0.0, z1=50.0):
    """The side of a round domain (an n-gon wall), triangles oriented out of the domain."""
    t = np.linspace(0, 2 * math.pi, n, endpoint=False)
    p = np.stack([r * np.cos(t), r * np.sin(t)], axis=1)
    q = np.roll(p, -1, axis=0)
    lo = lambda a: np.column_stack([a, np.full(n, z0)])  # noqa: E731
    hi = lambda a: np.column_stack([a, np.full(n, z1)])  # noqa: E731
    # CCW polygon: (p, q, q_top) has its normal pointing outwards
    return np.concatenate([np.stack([lo(p), lo(q), hi(q)], axis=1), np.stack([lo(p), hi(q), hi(p)], axis=1)])


@pytest.mark.parametrize("wind_from, upwind", [(0.0, (0, 1)), (90.0, (1, 0)), (225.0, (-1, -1)), (270.0, (-1, 0))])
def test_the_inflow_part_of_a_round_side_faces_the_wind(wind_from, upwind):
    tri = _round_side()
    inflow = inflow_faces(tri, wind_from)
    centre = tri.mean(axis=1)[:, :2]
    side = centre @ np.asarray(upwind, float)
    # the faces on the upwind half take the flow in, the downwind half lets it out
    assert np.all(inflow[side > 1.0])
    assert not np.any(inflow[side < -1.0])
    assert inflow.mean() == pytest.approx(0.5, abs=0.02)


def test_parallel_allrun_decomposes_runs_mpi_and_reconstructs():
    text = allrun(2)
    assert "decomposePar" in text and "mpirun -np 2} simpleFoam -parallel" in text
    assert "reconstructPar -latestTime" in text and "OMPI_ALLOW_RUN_AS_ROOT=1" in text
    assert "mpirun" not in allrun(1) and "simpleFoam > log.simpleFoam" in allrun(1)


@pytest.fixture(scope="module")
def round_mesh():
    from test_domain import COST, box_building, city_surface
    from test_volume_mesh import MESH

    from cityseam.domain import close_domain, size_domain
    from cityseam.volume.mesh import mesh_volume

    b = [box_building("b0", 0, 0, 10, 20, 12)]
    spec = size_domain(b, dict(COST, guideline="manual", shape="round", inlet=3.0, outlet=3.0, lateral=3.0, top=3.0))
    surf, _ = city_surface(spec.boundary, [(0, 0, 10, 20, 12)], h_terrain=10.0, h_building=3.0)
    closed = close_domain(surf, spec, COST, max_size=25.0)
    vm = mesh_volume(closed, dict(MESH, max_size=25.0, terrain_size=10.0, building_size=3.0, optimize_steps=1))
    return spec, vm


def test_round_study_cases_share_one_mesh_and_turn_the_inflow_with_the_wind(round_mesh, tmp_path):
    from cityseam.export.openfoam_case import write_case

    spec, vm = round_mesh
    case = {"enabled": True, "u_ref": 3.0, "z_ref": 10.0, "z0": 0.1, "source": [], "iterations": 5, "processors": 2}
    cfg = {"case": case, "study": {"directions": [0.0, 90.0, 225.0], "sectors": 0, "height": 1.5,
                                   "resolution": 2.0, "climate": ""}}
    out = str(tmp_path)
    write_case(vm, spec, case, os.path.join(out, "openfoam"))
    site = SimpleNamespace(vmesh=vm, spec=spec, footprints=SimpleNamespace(frame=Frame("", "EPSG:26914", (5e5, 4e6),
                                                                                        26914)))
    path, rep = write_study(cfg, site, out)
    assert sorted(os.listdir(path)) == [".cityseam-files", "dir_000", "dir_090", "dir_225", "study.json"]
    assert rep["inflow_fraction"]["dir_090"] == pytest.approx(0.5, abs=0.05)
    for name, d in (("dir_000", 0.0), ("dir_090", 90.0), ("dir_225", 225.0)):
        c = os.path.join(path, name)
        link = os.path.join(c, "constant", "polyMesh")
        assert os.path.islink(link) and not os.path.isabs(os.readlink(link))
        assert os.path.samefile(link, os.path.join(out, "openfoam", "constant", "polyMesh"))
        assert os.path.exists(os.path.join(c, "case.foam")) and os.access(os.path.join(c, "Allrun"), os.X_OK)
        assert "numberOfSubdomains 2;" in open(os.path.join(c, "system", "decomposeParDict")).read()
        U = open(os.path.join(c, "0", "U")).read()
        # the freestream profile on the sides blows along the direction's flow: (-sin, -cos) of wind_from
        body = U.split("sides", 1)[1].split("freestreamValue", 1)[1].split(")\n)", 1)[0]
        vec = np.array(re.findall(r"\(([-0-9.e]+) ([-0-9.e]+) ([-0-9.e]+)\)", body), float)
        flow = -np.array([math.sin(math.radians(d)), math.cos(math.radians(d))])
        speed = np.linalg.norm(vec[:, :2], axis=1)
        assert speed.max() > 3.0
        assert np.allclose(vec[:, :2] / speed[:, None], flow, atol=1e-5)
        assert "residualControl" in open(os.path.join(c, "system", "fvSolution")).read()


# ---------------------------------------------------------------- climate and comfort classes

def test_weibull_exceedance_matches_the_hand_computed_probabilities(tmp_path):
    # two sectors, half the time each: c = 5, k = 2 and c = 10, k = 1 (frequencies given in %)
    clim = _climate(tmp_path, [(0, 50, 5.0, 2.0), (180, 50, 10.0, 1.0)])
    assert clim.frequency.tolist() == [0.5, 0.5]
    sec = sector_directions(clim, [0.0, 180.0])
    K = np.array([[1.0], [0.5]])  # speed ratio 1 from the north, 0.5 from the south
    p = exceedance(K, clim, sec, 4.0)
    # 0.5 exp(-(4/5)^2) + 0.5 exp(-(4/(0.5 * 10))^1) = 0.5 * 0.527292 + 0.5 * 0.449329
    assert p[0] == pytest.approx(0.5 * math.exp(-0.64) + 0.5 * math.exp(-0.8), rel=1e-12)
    assert p[0] == pytest.approx(0.488311, abs=1e-6)
    # a masked cell stays masked
    assert np.isnan(exceedance(np.array([[np.nan], [1.0]]), clim, sec, 4.0)[0])


@pytest.mark.parametrize("c, K, expected, unsafe", [
    (2.0, 1.0, "sitting", False),        # P(>4) = exp(-4) = 1.8 %
    (2.0, 1.5, "standing", False),       # c K = 3: P(>4) = exp(-16/9) = 16.9 %, P(>6) = exp(-4) = 1.8 %
    (4.5, 1.0, "strolling", False),      # P(>6) = 16.9 %, P(>8) = exp(-3.16) = 4.2 %; P(>15) = 0.0015 %
    (5.5, 1.0, "business walking", True),  # P(>8) = 12.1 %, P(>10) = 3.7 %; P(>15) = exp(-7.44) = 0.059 %
    (7.0, 1.0, "uncomfortable", True),   # P(>10) = exp(-2.04) = 13.0 %; P(>15) = exp(-4.59) = 1.0 % > 0.022 %
])
def test_a_uniform_speed_ratio_gets_the_class_the_lawson_table_predicts(tmp_path, c, K, expected, unsafe):
    clim = _climate(tmp_path, [(0, 1.0, c, 2.0)])
    field = np.full((1, 4, 5), K)
    field[0, 0, 0] = np.nan  # inside a building
    cls, bad, probs = comfort_classes(field, clim, sector_directions(clim, [0.0]))
    code = {cr.name: cr.code for cr in LAWSON_LDDC["classes"]}[expected]
    assert cls[0, 0] == 0 and not bad[0, 0]
    assert np.all(cls.ravel()[1:] == code)
    assert np.all(bad.ravel()[1:] == unsafe)
    assert probs["sitting"][1, 1] == pytest.approx(math.exp(-(4.0 / (c * K)) ** 2))


def test_a_climate_sector_no_direction_covers_is_refused(tmp_path):
    clim = _climate(tmp_path, [(0, 0.5, 4.0, 2.0), (180, 0.5, 4.0, 2.0)])
    with pytest.raises(CitySeamError, match="180 deg is 150 deg from the nearest simulated direction"):
        sector_directions(clim, [0.0, 30.0])
    # 330 is nearest to 0 across north, within half the spacing of 12 sectors
    clim = _climate(tmp_path, [(330, 0.5, 4.0, 2.0), (180, 0.5, 4.0, 2.0)])
    assert sector_directions(clim, [30.0 * i for i in range(12)]).tolist() == [11, 6]


def test_a_climate_file_with_bad_rows_names_the_row_and_column(tmp_path):
    with pytest.raises(CitySeamError, match="row 3: c = 'x' is not a number"):
        _climate(tmp_path, [(0, 0.5, 4.0, 2.0), (180, 0.5, "x", 2.0)])
    with pytest.raises(CitySeamError, match=r"lacks the column\(s\) \['k'\]"):
        _climate(tmp_path, [(0, 1.0, 4.0)], header="direction,frequency,c")
    with pytest.raises(CitySeamError, match="sum to 0.7"):
        _climate(tmp_path, [(0, 0.5, 4.0, 2.0), (180, 0.2, 4.0, 2.0)])


def test_terrain_triangles_are_sampled_linearly_at_the_grid_cells():
    grid = Grid(0.0, 10.0, 1.0, 10, 10)  # cell centres at 0.5 .. 9.5
    tri = np.array([[[0, 0, 0.0], [10, 0, 10.0], [0, 10, 20.0]], [[10, 0, 10.0], [10, 10, 30.0], [0, 10, 20.0]]])
    z = raster_triangles(tri, grid)
    X, Y = grid.centres()
    assert np.all(np.isfinite(z))
    assert np.allclose(z, X + 2 * Y)  # the plane z = x + 2 y through all four corners


def test_solver_logs_give_iterations_residuals_and_convergence():
    log = ("Time = 1\n\nsmoothSolver:  Solving for Ux, Initial residual = 1, Final residual = 0.01, No Iterations 2\n"
           "GAMG:  Solving for p, Initial residual = 0.5, Final residual = 0.04, No Iterations 3\n"
           "ExecutionTime = 1.2 s  ClockTime = 1 s\n\nTime = 2\n\n"
           "smoothSolver:  Solving for Ux, Initial residual = 0.1, Final residual = 0.001, No Iterations 2\n"
           "\nSIMPLE solution converged in 2 iterations\n\nEnd\n")
    st = parse_log(log)
    assert st["iterations"] == 2 and st["converged"] and st["ended"]
    assert st["first"] == {"Ux": 1.0, "p": 0.5} and st["final"] == {"Ux": 0.1, "p": 0.5}


# ---------------------------------------------------------------- the OKC study end to end

@needs_foam
@pytest.mark.slow
def test_okc_round_study_runs_in_parallel_and_maps_comfort_over_the_buildings(tmp_path):
    """One round OKC mesh, 4 directions on 2 MPI ranks each, then comfort.tif in EPSG:26914 over the buildings."""
    from conftest import SAMPLES
    from osgeo import gdal, ogr

    from cityseam import config as config_mod
    from cityseam import pipeline
    from cityseam.study.comfort import write_comfort
    from cityseam.study.solve import solve_study

    okc = os.path.join(SAMPLES, "okc")
    climate = tmp_path / "climate.csv"
    climate.write_text("direction,frequency,c,k\n0,0.2,4.0,2.0\n90,0.15,3.5,2.0\n180,0.4,5.5,2.2\n270,0.25,4.5,1.8\n")
    raw = {"project": {"name": "okc"},
           "footprints": {"path": "OKCSmallDomainJU2003.shp", "height_field": "AVGHT_M"},
           "terrain": {"dem": "okc_terrain.asc", "near_edge": 20.0, "max_edge": 150.0},
           "domain": {"shape": "round"},
           "mesh": {"building_size": 30.0, "terrain_size": 60.0, "max_size": 200.0, "optimize_steps": 1,
                    "formats": ["openfoam"]},
           "case": {"iterations": 15, "processors": 2},
           "study": {"directions": [0.0, 90.0, 180.0, 270.0], "climate": str(climate), "resolution": 4.0},
           "output": {"formats": ["stl"]}}
    cfg = config_mod.from_dict(raw, source="okc-study-test", base_dir=okc)
    out = str(tmp_path / "out")
    result = pipeline.run(cfg, out)
    assert result.report["study"]["cases"] == ["dir_000", "dir_090", "dir_180", "dir_270"]
    rep = solve_study(out, jobs=1, progress=lambda *a: None, cores=2)
    assert rep["status"] == "ok", {n: c.get("log_tail") for n, c in rep["cases"].items()}
    for name, c in rep["cases"].items():
        log = open(os.path.join(out, "study", name, "log.simpleFoam")).read()
        assert re.search(r"^nProcs\s*:\s*2$", log, re.M), name  # really ran on 2 MPI ranks
        assert (c["iterations"] == 15 or c["converged"]) and c["wall_s"] > 0
        for field in ("Ux", "k", "epsilon"):  # (p rises over the first iterations before it falls)
            assert c["final_residuals"][field] < 0.5 * c["first_residuals"][field], (name, field)
    comfort = write_comfort(out)
    ds = gdal.Open(os.path.join(out, "comfort", "comfort.tif"))
    assert ds.GetSpatialRef().GetAuthorityCode(None) == "26914"
    gt = ds.GetGeoTransform()
    x0, x1, y1, y0 = gt[0], gt[0] + gt[1] * ds.RasterXSize, gt[3], gt[3] + gt[5] * ds.RasterYSize
    shp = ogr.Open(os.path.join(okc, "OKCSmallDomainJU2003.shp"))  # kept: its layer dies with it
    fp = shp.GetLayer().GetExtent()  # (xmin, xmax, ymin, ymax)
    assert x0 < fp[0] and fp[1] < x1 and y0 < fp[2] and fp[3] < y1
    cls = ds.GetRasterBand(1).ReadAsArray()
    assert ds.GetRasterBand(1).GetColorTable() is not None
    assert 0.05 < (cls == 0).mean() < 0.6  # the buildings are masked, the streets are not
    assert set(np.unique(cls)) - {0} <= {1, 2, 3, 4, 5} and (cls > 0).any()
    assert sum(comfort["classes"].values()) == pytest.approx(1.0, abs=1e-3)
    polys = ogr.Open(os.path.join(out, "comfort", "comfort.geojson"))
    assert polys.GetLayer().GetFeatureCount() > 0
    for name in ("comfort.png", "speed_ratio_dir_090.png", "speed_ratio_dir_090.tif"):
        assert os.path.getsize(os.path.join(out, "comfort", name)) > 1000
