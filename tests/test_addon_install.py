"""Installing CitySeam the Addon Manager's way: package.xml as FreeCAD reads it, and a git copy
of the repository in a fresh FreeCAD user folder's Mod/CitySeam, before and after `make setup`."""
import os
import subprocess

import pytest

from workbench_helpers import ROOT, SCRIPTS, have, run_freecad

pytestmark = pytest.mark.skipif(not (have("freecad") and have("git")), reason="needs freecad and git")


def test_package_xml_reads_as_an_addon(Part):
    import FreeCAD  # importable once the Part fixture has put FreeCAD's library folder on sys.path

    md = FreeCAD.Metadata(os.path.join(ROOT, "package.xml"))
    assert md.Name == "CitySeam"
    wbs = md.Content["workbench"]
    assert len(wbs) == 1
    wb = wbs[0]
    assert wb.Classname == "CitySeamWorkbench"
    # the Addon Manager looks for the workbench's Init files and icon from these paths
    sub = os.path.normpath(os.path.join(ROOT, wb.Subdirectory))
    assert os.path.isfile(os.path.join(sub, "InitGui.py")) and os.path.isfile(os.path.join(sub, "Init.py"))
    assert os.path.isfile(os.path.join(ROOT, md.Icon)) and os.path.isfile(os.path.join(sub, wb.Icon))
    assert md.License[0]["name"] == "LGPL-2.1-or-later" and os.path.isfile(os.path.join(ROOT, md.License[0]["file"]))
    have_ver = tuple(int(x) for x in FreeCAD.Version()[:2])
    need_ver = tuple(int(x) for x in md.FreeCADMin.split(".")[:2])
    assert need_ver <= have_ver


def _addon_copy(tmp_path):
    """What the Addon Manager does for a git repository: clone it into <user folder>/Mod/CitySeam."""
    home = tmp_path / "fchome"
    (home / "Mod").mkdir(parents=True)
    dest = home / "Mod" / "CitySeam"
    subprocess.run(["git", "clone", "-q", "--depth", "1", f"file://{ROOT}", str(dest)], check=True)
    return dest


@pytest.mark.gui
@pytest.mark.slow
@pytest.mark.skipif(not have("xvfb-run"), reason="needs xvfb-run")
def test_addon_copy_loads_and_names_what_is_missing(tmp_path):
    dest = _addon_copy(tmp_path)
    assert not (dest / ".venv").exists()
    proc, res = run_freecad(tmp_path, os.path.join(SCRIPTS, "addon_install.py"), {"PYTHONPATH": ""}, gui=True)
    assert res is not None and res["ok"], (res, proc.stdout[-2000:], proc.stderr[-2000:])
    assert "CitySeamWorkbench" in res["workbenches"]
    # the installed copy is what runs, not this checkout
    assert res["workbench_file"].startswith(str(dest)) and res["library_file"].startswith(str(dest))
    assert {"CitySeam_RunAll", "CitySeam_VolumeMesh", "CitySeam_Export", "CitySeam_MakeFemMesh"} <= set(res["commands"])
    # without `make setup` the pinned packages are missing: the user is told which and how
    assert "netgen-mesher" in res["missing"] and "shapely" in res["missing"]
    box = res["missing_box"]
    assert box is not None and "netgen-mesher" in box and "make setup" in box and str(dest) in box


@pytest.mark.slow
def test_addon_copy_works_after_make_setup(tmp_path):
    dest = _addon_copy(tmp_path)
    # `make setup` in the installed copy makes its .venv; this checkout's (same pins) stands in for it
    os.symlink(os.path.join(ROOT, ".venv"), dest / ".venv")
    config = os.path.join(ROOT, "tests", "data", "workbench_okc_small", "okc_small.toml")
    proc, res = run_freecad(tmp_path, os.path.join(SCRIPTS, "addon_app.py"),
                            {"PYTHONPATH": "", "CITYSEAM_CONFIG": config})
    assert res is not None and res["ok"], (res, proc.stdout[-2000:], proc.stderr[-2000:])
    assert res["missing"] == []
    assert res["workbench_file"].startswith(str(dest)) and res["library_file"].startswith(str(dest))
    assert res["status"] == "ok" and res["solids"] > 0 and res["valid"]
