"""The ready-to-run OpenFOAM case: log-law inlet, named boundary conditions, tracer; simpleFoam runs and converges."""
import math
import os
import re

import numpy as np
import pytest
from test_domain import COST, box_building, city_surface
from test_volume_mesh import MESH, two_box_domain

from cityseam.core.model import CitySeamError, Frame
from cityseam.domain import close_domain, size_domain
from cityseam.export.openfoam_case import foam_bashrc, foam_run, log_law, write_case
from cityseam.volume.mesh import mesh_volume

CASE = {"enabled": True, "u_ref": 2.0, "z_ref": 10.0, "z0": 0.1, "source": [], "iterations": 150}
needs_foam = pytest.mark.skipif(foam_bashrc() is None, reason="OpenFOAM (Debian package openfoam) not installed")
# what Debian 13's OpenFOAM v1912 (built with GCC 14) prints at the first function object (the tracer)
FOAM_SHA1_BUG = re.compile(r'FOAM FATAL IO ERROR:\s*error in IOstream "sha1"')


def skip_on_foam_sha1_bug(log: str) -> None:
    """Skip, naming the cause, when simpleFoam stopped on this OpenFOAM build's broken SHA1 stream.

    Debian 13's v1912 cannot hash any function object's dictionary (its osha1stream lacks overflow(),
    which GCC 14's libstdc++ calls for single characters), so no case with a function object runs
    there; the case itself is not at fault. Any other failure still fails the test.
    """
    if FOAM_SHA1_BUG.search(log):
        pytest.skip('this OpenFOAM build stops at any function object with FOAM FATAL IO ERROR: error in IOstream '
                    '"sha1" (Debian 13\'s v1912 built with GCC 14; workaround: LD_PRELOAD the library built from '
                    'ci/openfoam-sha1-shim.cpp; see freecad_workbench/README.md)')


def test_only_the_sha1_stream_failure_is_skipped():
    debian13 = ('--> FOAM FATAL IO ERROR: \nerror in IOstream "sha1" for operation '
                'Foam::Ostream& Foam::operator<<(Ostream&, const word&)\n\nfile: sha1 at line 0.\n')
    with pytest.raises(pytest.skip.Exception, match='IOstream "sha1"'):
        skip_on_foam_sha1_bug(debian13)
    # any other fatal error is left to fail the test
    skip_on_foam_sha1_bug('--> FOAM FATAL IO ERROR: \nkeyword Uref is undefined in dictionary "0/U.boundaryField"')
    skip_on_foam_sha1_bug('--> FOAM FATAL ERROR: \nerror in IOstream "0/U"')


@pytest.fixture(scope="module")
def meshed():
    spec, closed = two_box_domain()
    return spec, mesh_volume(closed, dict(MESH, optimize_steps=1))


def test_log_law_hits_the_reference_speed():
    U, k, eps = log_law(np.array([10.0, 0.0, 100.0]), 2.0, 10.0, 0.1)
    assert U[0] == pytest.approx(2.0)
    assert U[1] == pytest.approx(0.0)
    ustar = 0.41 * 2.0 / math.log(10.1 / 0.1)
    assert k[0] == pytest.approx(ustar ** 2 / 0.3)
    assert eps[2] == pytest.approx(ustar ** 3 / (0.41 * 100.1))


def test_case_files_carry_the_boundary_conditions(meshed, tmp_path):
    spec, vm = meshed
    case = write_case(vm, spec, CASE, str(tmp_path / "openfoam"))
    U = open(os.path.join(case, "0", "U")).read()
    assert re.search(r"inlet\s*\{\s*type\s+atmBoundaryLayerInletVelocity;", U)
    assert "Uref            2;" in U and "Zref            10;" in U and "flowDir         (1 0 0);" in U
    assert re.search(r"side_left\s*\{\s*type\s+symmetry;", U)
    nut = open(os.path.join(case, "0", "nut")).read()
    assert re.search(r"terrain\s*\{\s*type\s+nutkAtmRoughWallFunction;\s*z0\s+uniform 0.1;", nut)
    assert re.search(r"buildings\s*\{\s*type\s+nutkAtmRoughWallFunction;", nut)
    p = open(os.path.join(case, "0", "p")).read()
    assert re.search(r"outlet\s*\{\s*type\s+fixedValue;", p)
    ctrl = open(os.path.join(case, "system", "controlDict")).read()
    assert "scalarTransport" in ctrl and "endTime         150;" in ctrl
    # default release point: upwind (x < 0, the buildings start at x = 0) and 2 m above the ground
    pt = [float(v) for v in re.search(r"points\s+\(\((\S+) (\S+) (\S+)\)\);", ctrl).groups()]
    assert pt[0] < 0 and pt[2] == pytest.approx(2.0)
    assert os.access(os.path.join(case, "Allrun"), os.X_OK)


def test_source_outside_the_domain_is_rejected(meshed, tmp_path):
    spec, vm = meshed
    frame = Frame("", "EPSG:26914", (1000.0, 2000.0))
    with pytest.raises(CitySeamError, match="outside the domain"):
        write_case(vm, spec, dict(CASE, source=[0.0, 0.0, 5.0]), str(tmp_path / "c"), frame=frame)
    # the same point in CRS coordinates lands inside after the origin shift
    write_case(vm, spec, dict(CASE, source=[1000.0 - 20.0, 2000.0 + 10.0, 3.0]), str(tmp_path / "c"), frame=frame)
    ctrl = open(os.path.join(str(tmp_path / "c"), "system", "controlDict")).read()
    assert "((-20 10 3))" in ctrl


def _residuals(log: str, field: str) -> list[float]:
    return [float(v) for v in re.findall(rf"Solving for {field}, Initial residual = ([0-9.eE+-]+)", log)]


@needs_foam
def test_simplefoam_runs_and_residuals_fall(meshed, tmp_path):
    spec, vm = meshed
    case = write_case(vm, spec, CASE, str(tmp_path / "openfoam"))
    r = foam_run("./Allrun", case, timeout=900)
    if r.returncode != 0:
        skip_on_foam_sha1_bug(open(os.path.join(case, "log.simpleFoam")).read())
    assert r.returncode == 0, r.stdout + open(os.path.join(case, "log.simpleFoam")).read()[-3000:]
    check = open(os.path.join(case, "log.checkMesh")).read()
    assert "Mesh OK." in check
    log = open(os.path.join(case, "log.simpleFoam")).read()
    assert "End" in log and "FOAM FATAL" not in log
    for field in ("Ux", "p", "k", "epsilon"):
        res = _residuals(log, field)
        assert len(res) >= 100, field
        assert np.mean(res[-10:]) < 0.05 * np.mean(res[:3]), field
    last = sorted((d for d in os.listdir(case) if re.fullmatch(r"\d+", d)), key=int)[-1]
    assert int(last) > 0
    s = open(os.path.join(case, last, "s")).read()
    vals = np.array([float(v) for v in s.split("internalField")[1].split("(")[1].split(")")[0].split()])
    assert len(vals) == len(vm.tets) and vals.max() > 0 and vals.min() > -1e-6


@needs_foam
def test_round_domain_case_uses_freestream_sides(tmp_path):
    b = [box_building("b0", 0, 0, 10, 20, 12)]
    spec = size_domain(b, dict(COST, guideline="manual", shape="round", inlet=3.0, outlet=3.0, lateral=3.0, top=3.0))
    surf, _ = city_surface(spec.boundary, [(0, 0, 10, 20, 12)], h_terrain=10.0, h_building=3.0)
    closed = close_domain(surf, spec, COST, max_size=25.0)
    vm = mesh_volume(closed, dict(MESH, max_size=25.0, terrain_size=10.0, building_size=3.0, optimize_steps=1))
    case = write_case(vm, spec, dict(CASE, iterations=2), str(tmp_path / "round"))
    U = open(os.path.join(case, "0", "U")).read()
    assert re.search(r"sides\s*\{\s*type\s+freestreamVelocity;\s*freestreamValue nonuniform List<vector>", U)
    r = foam_run("checkMesh", case, timeout=300)
    assert "Mesh OK." in r.stdout
    # the fields parse and two iterations run
    r = foam_run("simpleFoam", case, timeout=300)
    if r.returncode != 0:
        skip_on_foam_sha1_bug(r.stdout + r.stderr)
    assert r.returncode == 0 and "FOAM FATAL" not in r.stdout, r.stdout[-3000:]


@needs_foam
@pytest.mark.slow
def test_okc_coarse_case_runs(tmp_path):
    """The real OKC pipeline on a coarse setting: checkMesh accepts the named patches, simpleFoam converges."""
    from conftest import SAMPLES

    from cityseam import config as config_mod
    from cityseam import pipeline
    from cityseam.export.mesh import write_mesh

    okc = os.path.join(SAMPLES, "okc")
    raw = {"project": {"name": "okc"},
           "footprints": {"path": "OKCSmallDomainJU2003.shp", "height_field": "AVGHT_M"},
           "buildings": {"engine": "occ"},
           "terrain": {"dem": "okc_terrain.asc", "near_edge": 10.0, "max_edge": 120.0},
           "domain": {"guideline": "cost732", "wind_from": 180.0},
           "mesh": {"building_size": 10.0, "terrain_size": 25.0, "max_size": 150.0, "optimize_steps": 1,
                    "threads": 1},
           "case": {"iterations": 60}}
    cfg = config_mod.from_dict(raw, source="okc-test", base_dir=okc)
    tol = pipeline.tolerances(cfg)
    fset = pipeline.stage_footprints(cfg, tol)
    buildings, _ = pipeline.stage_buildings(cfg, fset, tol)
    spec = pipeline.stage_domain(cfg, buildings)
    _, surface, _ = pipeline.stage_surface(cfg, fset, buildings, spec, tol)
    closed = pipeline.stage_close(cfg, surface, spec, tol)
    vm = pipeline.stage_volume_mesh(cfg, closed)
    rep = vm.report()
    q = rep["quality"]
    assert q["min_dihedral_deg"] > 1.0
    below10 = q["histogram"]["0-5"] + q["histogram"]["5-10"]
    assert below10 < 1e-3 * rep["tetrahedra"]
    assert vm.volumes().sum() == pytest.approx(rep["mesher"]["domain_volume_m3"], rel=1e-9)
    out = str(tmp_path)
    write_mesh(vm, out, ["openfoam"], fset.frame, "okc")
    r = foam_run("checkMesh", os.path.join(out, "okc_openfoam"), timeout=600)
    assert "Mesh OK." in r.stdout, r.stdout[-3000:]
    for name in ("terrain", "buildings", "inlet", "outlet", "side_left", "side_right", "top"):
        assert re.search(rf"^\s+{name}\s+{rep['patches'][name]}\s", r.stdout, re.M), name
    case = write_case(vm, spec, cfg["case"], os.path.join(out, "openfoam"), fset.frame)
    r = foam_run("./Allrun", case, timeout=1800)
    log = open(os.path.join(case, "log.simpleFoam")).read()
    if r.returncode != 0:
        skip_on_foam_sha1_bug(log)
    assert r.returncode == 0 and "FOAM FATAL" not in log, log[-3000:]
    for field in ("Ux", "p"):
        res = _residuals(log, field)
        assert np.mean(res[-10:]) < 0.2 * np.mean(res[:3]), field
