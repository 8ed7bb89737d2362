"""The full OKC sample from New site to an OpenFOAM case with "Run all" in the real FreeCAD GUI
(Xvfb, a subprocess running tests/gui_scripts/gui_okc_full.py); ~3 minutes."""
import json
import os

import pytest

from workbench_helpers import OKC_TOML, ROOT, SCRIPTS, have, library_stages, run_freecad

pytestmark = [pytest.mark.gui, pytest.mark.slow,
              pytest.mark.skipif(not (have("freecad") and have("xvfb-run")), reason="needs freecad and xvfb-run")]

PATCHES = {"terrain", "buildings", "inlet", "outlet", "side_left", "side_right", "top"}


def _summary_line(stdout):
    lines = [ln for ln in stdout.splitlines() if ln.startswith("CITYSEAM_RESULT ")]
    return json.loads(lines[-1][len("CITYSEAM_RESULT "):]) if lines else None


@pytest.fixture(scope="module")
def okc_full(tmp_path_factory):
    need = {"stage_domain", "stage_surface", "stage_close", "stage_volume_mesh"}
    if not need <= library_stages():
        pytest.skip("the library has no domain / surface / mesh stages yet")
    tmp = tmp_path_factory.mktemp("gui_okc_full")
    out = os.path.join(str(tmp), "case")
    shots = os.path.join(ROOT, "tests", "output", "gui", "okc_full")  # docs/screenshots only when run by hand
    proc, res = run_freecad(tmp, os.path.join(SCRIPTS, "gui_okc_full.py"), {
        "CITYSEAM_CONFIG": OKC_TOML, "CITYSEAM_GUI_OUT": out, "CITYSEAM_GUI_SHOTS": shots},
        gui=True, timeout=2400)
    summary = _summary_line(proc.stdout)
    assert res is not None and summary is not None, proc.stdout[-3000:] + proc.stderr[-3000:]
    return proc, summary, res


def test_run_all_on_full_okc_reaches_an_openfoam_case(okc_full):
    proc, summary, res = okc_full
    assert proc.returncode == 0 and summary["ok"], summary["errors"]
    assert res["run_all"]["outcome"] is True
    assert all(s == "ok" for s in res["status"].values()), res["status"]
    assert summary["tets"] > 100_000
    assert summary["tets"] == res["tets_property"]
    assert PATCHES <= set(summary["patches"]), summary["patches"]
    assert res["boundary_exists"] and os.path.isfile(res["boundary_file"])
    # the Volume mesh object shows the whole boundary, every face coloured, one non-empty group per patch
    assert res["mesh_type"] == "Mesh::FeaturePython"
    assert PATCHES <= set(res["face_groups"]) and all(n > 0 for n in res["face_groups"].values())
    assert res["boundary_faces"] == sum(res["face_groups"].values())
    # a new volume mesh hides the domain's top, so the city shows; the patch counts keep it
    assert res["hidden_patches"] == ["top"]
    assert res["shown_faces"] == res["face_colors"] == res["boundary_faces"] - res["face_groups"]["top"]
    # HiddenPatches = [] shows the whole boundary again without touching the object (no remeshing)
    assert res["shown_faces_all"] == res["face_colors_all"] == res["boundary_faces"]
    assert "Touched" not in res["state_after_show_all"] and res["show_all_s"] < 5.0


def test_screenshots_show_the_mesh(okc_full):
    _, summary, res = okc_full
    assert len(res["screenshots"]) == 3
    for path in res["screenshots"]:
        from PIL import Image
        img = Image.open(path).convert("L")
        lo, hi = img.getextrema()
        assert hi - lo > 60 and len(set(img.resize((160, 112)).getdata())) > 8, path


def test_gui_freeze_stays_bounded(okc_full):
    """The event loop runs while the worker meshes, and putting the finished 580k-tet result into
    the document (a coloured boundary Mesh and the tets as an .npz) blocks it only briefly (it was
    54 s with per-tet colours on a FemMesh, then 14 s with the FemMesh alone)."""
    _, summary, res = okc_full
    assert res["run_all"]["ticks"] > 10
    assert summary["longest_freeze_s"] < 3.0, summary
