"""End to end: the CLI on the OKC sample, the check command, and bad input with exit code 1."""
import json
import os
import re
import subprocess
import sys

import pytest
from conftest import OKC_SHP, ROOT, SAMPLES

CLI = [sys.executable, "-m", "cityseam"]


def _run(args, **kw):
    env = dict(os.environ, PYTHONPATH=os.path.join(ROOT, "lib"))
    return subprocess.run(CLI + args, capture_output=True, text=True, env=env, **kw)


def _okc_config(tmp_path):
    """The OKC sample (footprints, constructed terrain, walk, COST 732 domain) with coarse sizes."""
    okc = os.path.join(SAMPLES, "okc")
    p = tmp_path / "okc.toml"
    p.write_text(f"""
[project]
name = "okc"
[footprints]
path = "{okc}/OKCSmallDomainJU2003.shp"
height_field = "AVGHT_M"
[buildings]
engine = "walk"
[terrain]
dem = "{okc}/okc_terrain.asc"
near_edge = 12.0
max_edge = 120.0
[domain]
wind_from = 180.0
[mesh]
building_size = 12.0
terrain_size = 30.0
max_size = 200.0
optimize_steps = 1
formats = ["openfoam", "gmsh", "vtu", "stl"]
[case]
iterations = 50
""")
    return str(p)


def test_check_prints_the_accounting():
    r = _run(["check", os.path.join(SAMPLES, "okc", "okc.toml")])
    assert r.returncode == 0, r.stderr
    assert "footprints: 155 in, 155 used, 0 repaired, 0 rejected" in r.stdout
    assert "config OK" in r.stdout


def test_bad_config_exits_1_with_every_problem(tmp_path):
    p = tmp_path / "bad.toml"
    p.write_text(f'[footprints]\npath = "{OKC_SHP}"\nheight_field = "AVGHT_M"\nheigth_scale = 2\n'
                 '[buildings]\nengine = "fast"\n')
    r = _run(["run", str(p), "--out", str(tmp_path / "o")])
    assert r.returncode == 1
    assert "heigth_scale: unknown key" in r.stderr
    assert "engine = 'fast': allowed values are" in r.stderr
    assert not (tmp_path / "o").exists()  # nothing written for an invalid config


def test_missing_height_field_names_file_and_fields(tmp_path):
    p = tmp_path / "bad.toml"
    p.write_text(f'[footprints]\npath = "{OKC_SHP}"\nheight_field = "HEIGHT"\n')
    r = _run(["check", str(p)])
    assert r.returncode == 1
    assert "OKCSmallDomainJU2003.shp" in r.stderr and "HEIGHT" in r.stderr and "AVGHT_M" in r.stderr


@pytest.mark.slow
def test_okc_end_to_end(tmp_path):
    cfg = _okc_config(tmp_path)
    out = tmp_path / "out"
    r = _run(["run", cfg, "--out", str(out)], timeout=1800)
    assert r.returncode == 0, r.stdout + r.stderr
    rep = json.loads((out / "report.json").read_text())
    assert rep["status"] == "ok"
    fp = rep["footprints"]
    assert (fp["input"], fp["used"], fp["rejected"]) == (155, 155, 0)
    assert rep["buildings"]["engine"] == "walk"
    assert rep["buildings"]["count"] == 155
    assert abs(rep["buildings"]["volume_m3"] - 6275793) / 6275793 < 1e-3
    s = rep["surface"]
    assert s["boundary_loops"] == 1 and s["self_intersections"] == 0
    assert s["qt"]["mean"] >= 0.85 and s["degenerate"] == 0
    m = rep["mesh"]
    assert m["tetrahedra"] > 1000
    assert {"terrain", "buildings", "inlet", "outlet", "side_left", "side_right", "top"} <= set(m["patches"])
    for key in ("footprints", "buildings", "surface", "close", "volume_mesh", "export_mesh"):
        assert key in rep["timings_s"]
        assert 50 < rep["peak_memory_mib_after"][key] <= rep["peak_memory_mib"]  # the process's peak, monotone
    assert f"memory:     peak {rep['peak_memory_mib']:,.0f} MiB" in r.stdout
    for p in rep["outputs"]:
        assert os.path.exists(p), p
    names = {os.path.basename(p) for p in rep["outputs"]}
    assert {"okc_buildings.step", "surface_binary.stl", "surface.vtu", "report.html", "rejected.geojson"} <= names
    assert not {"surface.stl", "surface.obj"} & names  # ASCII STL and OBJ only on request
    # the case and the mesh formats asked for, each read back in its own way
    for f in ("points", "faces", "owner", "neighbour", "boundary"):
        assert os.path.getsize(out / "openfoam" / "constant" / "polyMesh" / f) > 0, f
    boundary = (out / "openfoam" / "constant" / "polyMesh" / "boundary").read_text()
    for patch in ("terrain", "buildings", "inlet", "outlet", "side_left", "side_right", "top"):
        assert f"\n    {patch}\n" in boundary, patch
    assert (out / "okc_gmsh22.msh").read_text().startswith("$MeshFormat\n2.2")
    assert b"<VTKFile" in (out / "okc.vtu").read_bytes()[:200]
    # every output in the folder is listed, and everything listed is there
    listed = {os.path.relpath(p, out).split(os.sep)[0] for p in rep["outputs"]}
    present = {n for n in os.listdir(out) if not n.startswith(".")} - {"report.json"}
    assert listed == present
    # no temporary (half-written) file is left behind
    leftovers = [f for _, _, files in os.walk(out) for f in files if ".part" in f]
    assert leftovers == []
    assert "Outputs in" in r.stdout
    size = os.path.getsize(out / "surface_binary.stl")
    assert re.search(rf"\n  surface_binary\.stl +{size / 1e6:,.1f} MB\n", r.stdout), r.stdout  # each output's size


def test_stage_export_writes_only_the_parts_asked_for(tmp_path):
    """The one export function (used by `cityseam run` and the workbench's Export object)."""
    from cityseam import config, pipeline
    from cityseam.core.report import Report

    cfg = config.load(str(_okc_config(tmp_path)))
    tol = pipeline.tolerances(cfg)
    site = pipeline.Site(cfg=cfg, tol=tol)
    site.footprints = pipeline.stage_footprints(cfg, tol)
    report = Report(cfg.source, cfg.to_dict())
    out = tmp_path / "out"
    out.mkdir()
    # no buildings, surface or mesh yet: asking for them writes nothing
    assert pipeline.stage_export(cfg, site, str(out), report, ("buildings", "surface", "mesh")) == []
    paths = pipeline.stage_export(cfg, site, str(out), report, ("footprints",))
    assert [os.path.basename(p) for p in paths] == ["rejected.geojson"]
    assert report.data["footprints"]["used"] == 155 and "frame" in report.data
    site.buildings, _ = pipeline.stage_buildings(cfg, site.footprints, tol)
    calls = []
    names = {os.path.basename(p) for p in pipeline.stage_export(cfg, site, str(out), report, ("buildings",),
                                                                lambda m, f: calls.append((m, f)))}
    assert {"okc_buildings.step", "okc_buildings.stl", "okc_buildings.obj"} <= names, names
    # per-file progress with each file's size, within the export's share for the buildings (0.2-0.4)
    size = os.path.getsize(out / "okc_buildings.stl") / 1e6
    assert any(m.startswith(f"export: okc_buildings.stl {size:,.1f} MB in ") for m, _ in calls), calls
    assert all(0.2 <= f <= 0.4 for _, f in calls) and calls[-1][1] == 0.4
    with pytest.raises(ValueError, match="unknown parts"):
        pipeline.stage_export(cfg, site, str(out), report, ("buildings", "html"))
