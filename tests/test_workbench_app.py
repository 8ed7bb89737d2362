"""The CitySeam document objects at App level: freecadcmd in a subprocess on the OKC sample."""
import os

import pytest

from workbench_helpers import OKC_TOML, ROOT, SCRIPTS, have, library_stages, run_freecad

pytestmark = pytest.mark.skipif(not have("freecadcmd"), reason="freecadcmd not installed")


def test_property_names_are_unique_per_object():
    """Config-key properties never collide with links, results or FreeCAD's own properties."""
    import importlib
    import sys

    from cityseam import config
    from cityseam.core import occ

    occ.app()  # FreeCAD importable in this interpreter
    if ROOT not in sys.path:
        sys.path.insert(0, ROOT)
    base = importlib.import_module("freecad_workbench.objects.base")
    nouns = ("site", "footprints", "buildings", "domain", "surface", "closure", "volume_mesh", "export", "study")
    proxies = [c for n in nouns for c in vars(importlib.import_module(f"freecad_workbench.objects.{n}")).values()
               if isinstance(c, type) and issubclass(c, base.StageProxy) and c is not base.StageProxy]
    assert len({p.NOUN for p in proxies}) == len(nouns)
    for p in proxies:
        keys = [base.prop_name(s, k) for s in p.SECTIONS for k in config.SCHEMA[s]]
        others = [n for n, _d, _r in p.LINKS] + [n for _t, n, _d in p.OUTPUTS] + \
            ["Shape", "Mesh", "FemMesh", "Placement", "Label", "Status", "Report", "Signature", "ElapsedSeconds"]
        assert len(set(keys)) == len(keys), p.NOUN
        assert not set(keys) & set(others), (p.NOUN, set(keys) & set(others))


def _app_run(tmp, stages=()):
    proc, res = run_freecad(tmp, os.path.join(SCRIPTS, "app_okc.py"), {
        "CITYSEAM_CONFIG": OKC_TOML, "CITYSEAM_APP_OUT": str(tmp), "CITYSEAM_APP_STAGES": ",".join(stages)},
        timeout=1500)
    assert res is not None, proc.stdout[-3000:] + proc.stderr[-3000:]
    assert res["ok"], "\n".join(res["errors"])
    return res


@pytest.fixture(scope="module")
def app_run(tmp_path_factory):
    return _app_run(tmp_path_factory.mktemp("app"))


def test_footprints_account_for_every_okc_feature(app_run):
    fp = app_run["first"]["footprints"]
    assert fp["status"] == "ok"
    assert fp["input"] == 155 and fp["rejected"] == 0 and fp["used"] + fp["repaired"] == 155
    assert fp["faces"] >= 155  # one planar face per polygon part


def test_buildings_are_valid_solids_with_the_prism_volume(app_run):
    b = app_run["first"]["buildings"]
    assert b["status"] == "ok" and b["valid"] and b["closed"]
    assert b["solids"] >= b["count"] > 0
    # the OKC footprints are disjoint: the union's volume is the sum of the prisms (~6,275,793 m3)
    assert b["volume"] == pytest.approx(app_run["prism_volume"], rel=1e-9)
    assert b["volume_prop"] == pytest.approx(app_run["prism_volume"], rel=1e-9)
    assert app_run["prism_volume"] == pytest.approx(6_275_793, rel=1e-4)
    assert 100 < b["zmax_m"] < 200  # metres shown as FreeCAD millimetres: the tallest tower ~150 m


def test_properties_carry_the_schema_docs_as_tooltips(app_run):
    from cityseam import config
    assert config.SCHEMA["footprints"]["height_field"].doc in app_run["tooltips"]["HeightField"]
    assert config.SCHEMA["buildings"]["engine"].doc in app_run["tooltips"]["Engine"]


def test_changing_a_property_recomputes_the_dependents(app_run):
    assert "Footprints" in app_run["touched_after_change"]
    b = app_run["scaled"]["buildings"]
    assert b["status"] == "ok" and b["valid"]
    assert b["volume"] == pytest.approx(2 * app_run["prism_volume"], rel=1e-9)  # heights x 2


def test_document_saves_reopens_and_recomputes(app_run):
    re_ = app_run["reopened"]
    assert re_["buildings"]["volume"] == pytest.approx(2 * app_run["prism_volume"], rel=1e-9)  # stored shape
    assert re_["footprints"]["input"] == 155
    assert app_run["restored_property"] and app_run["restored_ground_reference"] == "min"
    assert app_run["cache_after_reopen"] is False  # results are recomputed on demand, not stored twice
    after = app_run["after_reopen"]
    assert after["buildings"]["status"] == "ok" and after["buildings"]["valid"]
    assert after["buildings"]["volume"] == pytest.approx(app_run["prism_volume"], rel=1e-9)


@pytest.mark.slow
def test_surface_and_closed_domain_save_reopen_and_wind_change(tmp_path):
    need = {"stage_domain", "stage_surface", "stage_close"}
    if not need <= library_stages():
        pytest.skip("the library has no domain / surface / close stages yet")
    res = _app_run(tmp_path, ("domain", "surface", "closure"))
    for key in ("chain_first", "chain_reopened", "chain_wind270"):
        snap = res[key]
        s, c, d = snap["surface"], snap["closure"], snap["domain"]
        assert d["status"] == "ok" and d["shape_valid"] and 0 < d["blockage"] < 0.03, key
        assert s["status"] == "ok" and s["facets"] > 0 and s["colors"] == s["facets"], key
        assert "terrain" in s["patches"], key
        assert c["status"] == "ok" and c["watertight"] and c["solid"], key
        assert {"terrain", "buildings", "inlet", "outlet", "top"} <= set(c["patches"]), key
        assert sum(c["patches"].values()) == c["facets"] == c["colors"], key
    # the stored meshes come back as they were saved
    assert res["chain_reopened"]["closure"]["patches"] == res["chain_first"]["closure"]["patches"]
    # wind from the west instead of the south: the inlet is now on another side of a new domain
    assert res["chain_wind270"]["domain"]["area"] != pytest.approx(res["chain_first"]["domain"]["area"], rel=1e-6) \
        or res["chain_wind270"]["closure"]["patches"] != res["chain_first"]["closure"]["patches"]


SMALL_TOML = os.path.join(ROOT, "tests", "data", "workbench_okc_small", "okc_small.toml")


@pytest.mark.slow
def test_run_site_macro_matches_cityseam_run(tmp_path):
    """The whole pipeline headless (a 160 m clip of OKC, coarse sizes), then the OpenFOAM macro."""
    out = tmp_path / "macro_out"
    proc, _ = run_freecad(tmp_path, os.path.join(ROOT, "macros", "CitySeam_RunSite.FCMacro"),
                          {"CITYSEAM_CONFIG": SMALL_TOML, "CITYSEAM_OUT": str(out)}, timeout=1800)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    import json
    report = json.loads((out / "report.json").read_text())
    assert report["status"] == "ok"
    fp = report["footprints"]
    assert fp["input"] == 155 and fp["used"] + fp["repaired"] + fp["rejected"] == 155 and fp["used"] >= 4
    assert report["mesh"]["tetrahedra"] > 0
    for path in report["outputs"]:
        assert os.path.exists(path), path
    assert (out / "site.FCStd").stat().st_size > 0
    # the document reopens with its objects (checked at App level in a second run)
    proc2, res = run_freecad(tmp_path, os.path.join(SCRIPTS, "app_reopen.py"),
                             {"CITYSEAM_DOCUMENT": str(out / "site.FCStd")})
    assert res is not None and res["ok"], proc2.stdout[-2000:] + str(res)
    assert res["objects"]["buildings"]["status"] == "ok"
    assert res["objects"]["buildings"]["volume"] == pytest.approx(report["buildings"]["volume_m3"], rel=1e-9)

    # the OpenFOAM export macro on the saved document: the volume mesh is read back from the
    # saved FemMesh (not remeshed) and the case is written
    case_out = tmp_path / "case_out"
    proc3, _ = run_freecad(tmp_path, os.path.join(ROOT, "macros", "CitySeam_ExportOpenFOAM.FCMacro"),
                           {"CITYSEAM_DOCUMENT": str(out / "site.FCStd"), "CITYSEAM_OUT": str(case_out)},
                           timeout=1800)
    assert proc3.returncode == 0, proc3.stdout[-3000:] + proc3.stderr[-3000:]
    polymesh = [os.path.join(d, "points") for d, _s, files in os.walk(case_out) if d.endswith("polyMesh")]
    assert polymesh and all(os.path.getsize(p) > 0 for p in polymesh), list(os.walk(case_out))
    assert "volume mesh read back from the document" in proc3.stdout + proc3.stderr  # not remeshed


def test_import_footprints_macro(tmp_path):
    out = tmp_path / "fp_out"
    proc, _ = run_freecad(tmp_path, os.path.join(ROOT, "macros", "CitySeam_ImportFootprints.FCMacro"), {
        "CITYSEAM_FOOTPRINTS": os.path.join(ROOT, "samples", "okc", "OKCSmallDomainJU2003.shp"),
        "CITYSEAM_OUT": str(out)})
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    text = proc.stdout + proc.stderr
    assert "155 features read" in text and "0 rejected" in text  # AVGHT_M guessed as the height field
    assert (out / "footprints.FCStd").stat().st_size > 0


# ---------------------------------------------------------------- the wind study

LAWSON_HEX = {"#1a9641", "#a6d96a", "#ffffbf", "#fdae61", "#d7191c", "#7b3294"}


def study_toml(tmp, directions=(0.0, 180.0), iterations=10, climate_c=(3.0, 3.5)) -> str:
    """A round-domain study on the 160 m OKC clip (4 buildings, coarse cells) with a two-sector climate."""
    okc = os.path.join(ROOT, "samples", "okc")
    climate = os.path.join(str(tmp), "climate.csv")
    with open(climate, "w") as fh:
        fh.write(f"direction,frequency,c,k\n0,0.4,{climate_c[0]},2.0\n180,0.6,{climate_c[1]},2.0\n")
    path = os.path.join(str(tmp), "study.toml")
    with open(path, "w") as fh:
        fh.write(f"""[project]
name = "okc_study"
[footprints]
path = "{okc}/OKCSmallDomainJU2003.shp"
height_field = "AVGHT_M"
clip = [634173.26, 3925510.47, 634333.26, 3925670.47]
[terrain]
dem = "{okc}/okc_terrain.asc"
near_edge = 4.0
max_edge = 40.0
[domain]
shape = "round"
[mesh]
building_size = 5.0
terrain_size = 10.0
max_size = 40.0
threads = 1
formats = ["openfoam"]
[case]
iterations = {iterations}
[study]
directions = {list(directions)}
resolution = 2.0
climate = "{climate}"
[output]
dir = "{tmp}/out"
formats = ["stl"]
""")
    return path


@pytest.fixture(scope="module")
def study_run(tmp_path_factory):
    if "stage_volume_mesh" not in library_stages() or not (have("simpleFoam") or os.path.exists(
            "/usr/share/openfoam/etc/bashrc")):
        pytest.skip("needs the volume mesh stage and OpenFOAM")
    tmp = tmp_path_factory.mktemp("study")
    proc, res = run_freecad(tmp, os.path.join(SCRIPTS, "app_study.py"), {
        "CITYSEAM_CONFIG": study_toml(tmp), "CITYSEAM_APP_OUT": str(tmp)}, timeout=600)
    assert res is not None, proc.stdout[-3000:] + proc.stderr[-3000:]
    assert res["ok"], "\n".join(res["errors"])
    return res


def test_the_study_object_carries_the_study_keys_as_typed_properties(study_run):
    from cityseam import config
    props, tips = study_run["properties"], study_run["tooltips"]
    assert props["Directions"] == "App::PropertyFloatList" and props["Sectors"] == "App::PropertyInteger"
    assert props["Climate"] == "App::PropertyFile" and props["Height"] == "App::PropertyFloat"
    assert props["Map"] == "App::PropertyEnumeration" and props["Jobs"] == "App::PropertyInteger"
    for key in ("directions", "sectors", "height", "resolution", "climate"):
        assert config.SCHEMA["study"][key].doc in tips[key.capitalize()], key
    v = study_run["values"]
    assert v["Directions"] == [0.0, 180.0] and v["Sectors"] == 0 and v["Resolution"] == 2.0
    assert v["Height"] == config.SCHEMA["study"]["height"].default and v["Climate"].endswith("climate.csv")
    assert v["Processors"] == 1  # [case] processors stays on the Export
    assert study_run["site_members"][-1] == "Study"  # shown under the site


def test_recomputing_the_study_writes_one_case_per_direction(study_run):
    assert set(study_run["status"].values()) == {"ok"}, study_run["status"]
    assert study_run["cases"] == ["dir_000", "dir_180"] and all(study_run["allruns"])
    assert study_run["map_before_solve"]["facets"] == 0 and study_run["map_before_solve"]["maps"] == ["none"]


def test_solving_the_study_shows_the_comfort_map_over_the_site(study_run):
    assert study_run["solve_status"] == "ok"
    assert [s.split(":")[0] for s in study_run["case_summary"]] == ["dir_000", "dir_180"]
    assert all(": ok, 10 iterations" in s for s in study_run["case_summary"])
    fractions = [f for _m, f in study_run["progress"]]
    assert fractions == sorted(fractions) and fractions[-1] == 1.0  # the bar only moves forward
    c = study_run["comfort"]
    # two triangles and two colours per grid cell; 2 m cells over the buildings and a 20 m margin
    assert c["facets"] == 2 * c["cells"] == c["colors"] > 1000
    x0, y0, z0, x1, y1, z1 = c["bbox_m"]
    bx0, by0, bx1, by1 = study_run["buildings_bbox_m"]
    assert x0 < bx0 and y0 < by0 and bx1 < x1 and by1 < y1
    assert x0 == pytest.approx(bx0 - 20.0, abs=2.0) and y1 == pytest.approx(by1 + 20.0, abs=2.0)
    tz0, tz1 = study_run["terrain_z_m"]
    assert tz0 + 1.5 - 1e-6 <= z0 and z1 <= tz1 + 1.5 + 1e-6  # at pedestrian height over the terrain
    # coloured by the Lawson classes, the legend's shares sum to the map
    hexes = {"#" + "".join(f"{round(255 * v):02x}" for v in col) for col in c["distinct_colors"]}
    assert hexes <= LAWSON_HEX and len(hexes) >= 2
    legend = [line.split("\t") for line in c["legend"]]
    assert {h for h, _n, _a in legend} == LAWSON_HEX
    assert sum(float(a.rstrip(" %")) for _h, name, a in legend if not name.startswith("unsafe")) \
        == pytest.approx(100.0, abs=0.3)
    assert c["maps"] == ["comfort class", "speed ratio dir_000", "speed ratio dir_180"]


def test_the_speed_ratio_map_and_a_reopened_document_keep_the_grid(study_run):
    r, c = study_run["ratio"], study_run["comfort"]
    assert r["cells"] == c["cells"] and r["map"] == "speed ratio dir_000"
    assert len(r["distinct_colors"]) > 20  # a colour ramp, not a few classes
    assert study_run["reopened"]["directions"] == [0.0, 180.0]
    assert study_run["reopened"]["facets"] == c["facets"] == study_run["reopened"]["colors"]  # saved with the file
    assert study_run["reloaded"]["cells"] == c["cells"] and study_run["reloaded"]["legend"] == c["legend"]
