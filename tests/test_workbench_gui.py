"""The CitySeam workbench in the real FreeCAD GUI under Xvfb (a subprocess): commands on OKC,
the worker, a task panel with in-place validation, screenshots in tests/output/gui/."""
import os

import pytest

from workbench_helpers import OKC_TOML, ROOT, SCRIPTS, freecad_major_minor, have, library_stages, run_freecad

pytestmark = [pytest.mark.gui,
              pytest.mark.skipif(not (have("freecad") and have("xvfb-run")), reason="needs freecad and xvfb-run")]

SHOTS = os.path.join(ROOT, "tests", "output", "gui")


def _image_is_not_blank(path):
    from PIL import Image
    img = Image.open(path).convert("L")
    lo, hi = img.getextrema()
    colours = len(set(img.resize((160, 112)).getdata()))
    return hi - lo > 60 and colours > 8


SMALL_TOML = os.path.join(ROOT, "tests", "data", "workbench_okc_small", "okc_small.toml")


def _gui(tmp, stages, config=OKC_TOML, shots=SHOTS):
    os.makedirs(shots, exist_ok=True)
    proc, res = run_freecad(tmp, os.path.join(SCRIPTS, "gui_okc.py"), {
        "CITYSEAM_CONFIG": config, "CITYSEAM_GUI_OUT": shots, "CITYSEAM_GUI_STAGES": stages},
        gui=True, timeout=2400)
    assert res is not None, proc.stdout[-3000:] + proc.stderr[-3000:]
    assert res["ok"], "\n".join(res["errors"])
    return res


@pytest.fixture(scope="module")
def gui_run(tmp_path_factory):
    return _gui(tmp_path_factory.mktemp("gui"), "buildings")


@pytest.fixture(scope="module")
def gui_full(tmp_path_factory):
    need = {"stage_domain", "stage_surface", "stage_close", "stage_volume_mesh"}
    if not need <= library_stages():
        pytest.skip("the library has no domain / surface / mesh stages yet")
    # Run all on a 160 m clip of OKC with coarse sizes (the full sample takes many minutes to mesh)
    return _gui(tmp_path_factory.mktemp("gui_full"), "all", SMALL_TOML, os.path.join(SHOTS, "small"))


def test_workbench_activates_with_every_command(gui_run):
    assert gui_run["workbench"] == "CitySeamWorkbench"
    expected = {"CitySeam_NewSite", "CitySeam_ImportFootprints", "CitySeam_ImportTerrain", "CitySeam_Buildings",
                "CitySeam_Surface", "CitySeam_Domain", "CitySeam_VolumeMesh", "CitySeam_QualityReport",
                "CitySeam_Export", "CitySeam_RunAll"}
    assert expected <= set(gui_run["commands"])


def test_new_site_runs_in_the_worker_and_builds_okc(gui_run):
    assert gui_run["footprints"]["input"] == 155 and gui_run["footprints"]["rejected"] == 0
    b = gui_run["buildings"]
    assert b["status"] == "ok" and b["valid"] and b["solids"] >= b["count"] > 0
    assert b["volume"] == pytest.approx(6_275_793, rel=1e-4)
    # shown in FreeCAD's millimetres: the solids measure what the buildings measure
    assert b["shape_volume_m3"] == pytest.approx(b["volume"], rel=1e-9)
    assert 100_000 < b["zmax_mm"] < 200_000  # the tallest OKC tower is ~150 m


def test_task_panel_validates_in_place_and_accepts(gui_run):
    assert gui_run["buildings_panel_open"]
    assert any("height_scale" in p for p in gui_run["validation_bad"])
    assert "> 0" in gui_run["validation_label"]  # the library's rule, shown beside the field
    assert gui_run["validation_good"] == []
    assert gui_run["floor_height_after"] == pytest.approx(3.5)
    assert gui_run["panel_closed"]


def test_library_errors_reach_the_user_as_one_message_with_the_report(gui_run):
    text, details = gui_run["error_box"]
    assert "NO_SUCH_FIELD" in text and "no such field" in text and "AVGHT_M" in text
    assert "== Footprints" in details  # the stage reports, one click away
    assert gui_run["error_panel_still_open"]  # the user can fix the value in place
    assert gui_run["fixed_status"] == ["ok", "ok"]


def test_cancel_stops_the_worker_and_keeps_the_document(gui_run):
    assert gui_run["cancel_outcome"] is False
    assert any("Cancelled" in line for line in gui_run["cancel_log"])
    assert gui_run["cancel_volume_kept"]


def test_clicks_are_recorded_as_commands_and_preferences_persist(gui_run):
    assert gui_run["console_has_factory_calls"]
    assert gui_run["pref_threads"] == 3
    assert gui_run["report_tabs"] == 2  # footprints and buildings


def test_screenshots_show_something(gui_run):
    for path in gui_run["screenshots"]:
        assert os.path.getsize(path) > 2000, path
        assert _image_is_not_blank(path), path


@pytest.mark.slow
def test_run_all_reaches_an_openfoam_case_without_freezing(gui_full):
    assert gui_full["closure"]["status"] == "ok" and gui_full["closure"]["watertight"]
    vm = gui_full["volume_mesh"]
    assert vm["status"] == "ok" and vm["tets"] > 0
    # shown as a Mesh of its boundary, every face coloured by patch
    assert vm["type"] == "Mesh::FeaturePython" and vm["colored"]
    # CitySeam > Make FEM mesh: the same tets, one face group per patch with the same face counts
    assert vm["fem_tets"] == vm["tets"]
    assert vm["fem_groups"] == vm["patches"] and len(vm["patches"]) == 7
    # the Fem mesh shows under the volume mesh in the tree, and making it did not touch the volume mesh
    assert vm["fem_tree_parents"] and set(vm["fem_tree_parents"]) == {"Volume mesh"}
    assert "Touched" not in vm["fem_state_of_source"]
    assert gui_full["export"]["status"] == "ok"
    outputs = gui_full["export"]["outputs"]
    assert any(os.path.basename(p) == "report.json" for p in outputs)
    assert any("openfoam" in p for p in outputs), outputs
    run = dict(gui_full["steps"])["run all"]
    assert gui_full["footprints"]["input"] == 155
    # the GUI stayed responsive: the event loop never stalled for long while the worker ran
    # (Netgen runs in a child process; OCC/Python stages yield the GIL)
    assert run["max_gap_s"] < 10.0, run
    for path in gui_full["screenshots"]:
        assert _image_is_not_blank(path), path


# ---------------------------------------------------------------- the wind study and validation

def _legend_pixels(path, hexes, tol=24):
    """How many pixels of the image at ``path`` are within ``tol`` (per channel) of each colour of ``hexes``."""
    import numpy as np
    from PIL import Image
    img = np.asarray(Image.open(path).convert("RGB"), dtype=int)
    out = {}
    for h in hexes:
        rgb = np.array([int(h[i:i + 2], 16) for i in (1, 3, 5)])
        out[h] = int((np.abs(img - rgb).max(axis=2) <= tol).sum())
    return out


@pytest.fixture(scope="module")
def gui_study(tmp_path_factory):
    if "stage_volume_mesh" not in library_stages() or not os.path.exists("/usr/share/openfoam/etc/bashrc"):
        pytest.skip("needs the volume mesh stage and OpenFOAM")
    from test_workbench_app import study_toml
    tmp = tmp_path_factory.mktemp("gui_study")
    shots = os.path.join(SHOTS, "study")
    os.makedirs(shots, exist_ok=True)
    proc, res = run_freecad(tmp, os.path.join(SCRIPTS, "gui_study.py"), {
        "CITYSEAM_CONFIG": study_toml(tmp), "CITYSEAM_GUI_OUT": shots,
        "CITYSEAM_VALIDATE_OUT": str(tmp / "validation")}, gui=True, timeout=900)
    assert res is not None, proc.stdout[-3000:] + proc.stderr[-3000:]
    assert res["ok"], "\n".join(res["errors"])
    return res


def test_the_study_commands_are_registered_and_the_panel_parses_directions(gui_study):
    assert {"CitySeam_Study", "CitySeam_Solve", "CitySeam_Validate"} <= set(gui_study["commands"])
    assert gui_study["study_made"] and gui_study["legend_before_solve"].startswith("Not solved yet")
    assert gui_study["directions_text"] == "0, 180" and gui_study["directions_value"] == [0.0, 180.0]
    assert gui_study["directions_bad"] == ["[study] directions: '0 , 180, x': give numbers separated by commas"]
    assert gui_study["directions_good"] == []
    assert gui_study["study_status"] == "ok" and gui_study["cases"] == ["dir_000", "dir_180"]


def test_cancelling_a_solve_stops_the_solvers_and_leaves_the_study_unsolved(gui_study):
    assert gui_study["cancel_outcome"] is False
    assert any("Cancelled" in line for line in gui_study["cancel_log"])
    assert gui_study["cancel_report_status"] == "cancelled"  # the library stopped the running cases
    assert gui_study["cancel_kept"]
    assert gui_study["cancel_s"] < 15.0


@pytest.mark.skipif(freecad_major_minor() >= (1, 0), reason=(
    "FreeCAD 1.0 under Xvfb: the top-view screenshots of the map come out washed out to near white (the "
    "window's own view shows the colours), so the pixel counts cannot be taken there; checked on 0.20"))
def test_solve_shows_the_comfort_map_over_the_site_with_its_legend(gui_study):
    assert gui_study["solve_outcome"] is True and gui_study["solve_status"] == "ok"
    assert gui_study["map_facets"] == 2 * gui_study["map_cells"] > 1000
    assert gui_study["legend_swatches"] == len(gui_study["legend"]) == 6
    shown = gui_study["colors_in_map"]
    assert len(shown) >= 3  # several comfort classes in the streets
    on, off = (os.path.join(SHOTS, "study", n) for n in ("study_map_on.png", "study_map_off.png"))
    assert _image_is_not_blank(on) and _image_is_not_blank(off)
    # the map's class colours are what the 3D view shows from above, and they vanish with the map
    px_on, px_off = _legend_pixels(on, shown), _legend_pixels(off, shown)
    assert sum(px_on.values()) > 20_000, px_on  # of the 1000 x 800 image
    assert sum(px_off.values()) < 0.05 * sum(px_on.values()), (px_on, px_off)
    assert sum(1 for h in shown if px_on[h] > 200) >= 3, px_on


def test_validate_runs_a_coarse_case_a_and_shows_its_scatter_plot(gui_study):
    assert gui_study["validate_outcome"] is True and gui_study["validate_dialog"]
    assert "--cells-per-side" in gui_study["validate_args"] and "4" in gui_study["validate_args"]
    rows = gui_study["validate_rows"]
    assert {r[1] for r in rows} >= {"U", "V", "W", "speed", "k"}
    assert all(r[2] == "186" for r in rows)  # every measured point of case A scored
    assert all(0.0 <= float(r[3]) <= 1.0 for r in rows)  # hit rates
    (path, w, h), = gui_study["validate_images"]
    assert os.path.basename(path).startswith("scatter_") and w > 500 and h > 300
    sw, sh = gui_study["validate_shown_pixmap"]
    assert 0 < sw <= 1000 and 0 < sh <= 560 and abs(sw / sh - w / h) < 0.02
