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
    nouns = ("site", "footprints", "buildings", "domain", "surface", "closure", "volume_mesh", "export")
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
