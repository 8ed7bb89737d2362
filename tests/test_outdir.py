"""The output folder: one run at a time, staged outputs, nothing of the user's deleted, stale outputs
accounted for (cityseam.core.outdir, cityseam.core.io_util.atomic_dir, pipeline.run)."""
import json
import os
import subprocess
import sys
import textwrap

import pytest
from conftest import OKC_SHP, ROOT

from cityseam.core.io_util import MANIFEST, atomic_dir, atomic_open, owned_whole
from cityseam.core.model import CitySeamError
from cityseam.core.outdir import LOCK_NAME, STAGING_PREFIX, OutputDir


def _case(path, files=("system/controlDict", "constant/polyMesh/points")):
    """A folder written the way CitySeam writes one (atomic_dir: with its manifest)."""
    with atomic_dir(str(path)) as tmp:
        for f in files:
            with atomic_open(os.path.join(tmp, f)) as fh:
                fh.write("x\n")
    return str(path)


def _commit(out, outputs):
    def writer(path, finals, previous):
        with open(path, "w") as fh:
            json.dump({"status": "ok", "outputs": finals, "previous_outputs": previous}, fh)
    return out.commit(writer)


def test_a_folder_written_by_cityseam_lists_its_files_and_is_owned_whole(tmp_path):
    case = _case(tmp_path / "openfoam")
    listed = open(os.path.join(case, MANIFEST)).read().split()
    assert sorted(listed) == ["constant/polyMesh/points", "system/controlDict"]
    assert owned_whole(case)
    os.makedirs(os.path.join(case, "100"))
    open(os.path.join(case, "100", "U"), "w").write("solved\n")
    assert not owned_whole(case)


def test_rewriting_a_solved_case_moves_it_aside_and_keeps_the_users_results(tmp_path):
    case = _case(tmp_path / "openfoam")
    os.makedirs(os.path.join(case, "500"))
    open(os.path.join(case, "500", "U"), "w").write("solved field\n")
    open(os.path.join(case, "log.simpleFoam"), "w").write("Time = 500\n")
    user_old = tmp_path / "openfoam.old"
    user_old.mkdir()
    (user_old / "notes.txt").write_text("mine")
    _case(tmp_path / "openfoam", files=("system/controlDict",))
    aside = [n for n in os.listdir(tmp_path) if n.startswith("openfoam.previous-")]
    assert len(aside) == 1
    assert open(tmp_path / aside[0] / "500" / "U").read() == "solved field\n"
    assert (tmp_path / aside[0] / "log.simpleFoam").exists()
    assert sorted(os.listdir(tmp_path / "openfoam")) == [MANIFEST, "system"]
    assert (user_old / "notes.txt").read_text() == "mine"  # a folder CitySeam did not make is never touched


def test_rewriting_an_unchanged_case_replaces_it_without_a_copy(tmp_path):
    _case(tmp_path / "openfoam")
    _case(tmp_path / "openfoam", files=("system/fvSchemes",))
    assert sorted(os.listdir(tmp_path)) == ["openfoam"]
    assert os.path.exists(tmp_path / "openfoam" / "system" / "fvSchemes")
    assert not os.path.exists(tmp_path / "openfoam" / "system" / "controlDict")


def test_a_second_run_into_the_same_folder_is_refused_with_the_holder_named(tmp_path):
    with OutputDir(str(tmp_path)):
        with pytest.raises(CitySeamError) as err:
            with OutputDir(str(tmp_path)):
                pass
    assert "another cityseam run is writing into this folder" in str(err.value)
    assert f"pid {os.getpid()}" in str(err.value)
    with OutputDir(str(tmp_path)):  # free again once the first run is over
        pass


def test_the_lock_of_a_killed_run_is_free_again(tmp_path):
    script = textwrap.dedent(f"""
        import sys, time
        sys.path.insert(0, {os.path.join(ROOT, "lib")!r})
        from cityseam.core.outdir import OutputDir
        with OutputDir({str(tmp_path)!r}):
            print("locked", flush=True)
            time.sleep(60)
    """)
    proc = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE, text=True)
    try:
        assert proc.stdout.readline().strip() == "locked"
        with pytest.raises(CitySeamError):
            with OutputDir(str(tmp_path)):
                pass
        proc.kill()
        proc.wait()
        with OutputDir(str(tmp_path)) as out:  # the kernel dropped the lock; the dead run's staging goes
            names = os.listdir(tmp_path)
            assert [n for n in names if n.startswith(STAGING_PREFIX)] == [os.path.basename(out.staging)]
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert os.path.exists(tmp_path / LOCK_NAME)


def test_commit_replaces_outputs_removes_stale_ones_and_leaves_other_files(tmp_path):
    (tmp_path / "site.vtu").write_text("old")
    (tmp_path / "site_boundary.stl").write_text("old")
    (tmp_path / "notes.txt").write_text("the user's")
    (tmp_path / "report.json").write_text(json.dumps({"outputs": [str(tmp_path / "site.vtu"),
                                                                  str(tmp_path / "site_boundary.stl"),
                                                                  "/etc/passwd", "../outside.txt"]}))
    with OutputDir(str(tmp_path)) as out:
        (tmp_path / os.path.basename(out.staging) / "site.vtu").write_text("new")
        finals = _commit(out, None)
        stale = out.stale
    assert (tmp_path / "site.vtu").read_text() == "new"
    assert not (tmp_path / "site_boundary.stl").exists()
    assert stale == [{"path": str(tmp_path / "site_boundary.stl"), "action": "removed"}]
    assert (tmp_path / "notes.txt").read_text() == "the user's"
    assert os.path.exists("/etc/passwd")
    assert finals == [str(tmp_path / "site.vtu"), str(tmp_path / "report.json")]
    assert not [n for n in os.listdir(tmp_path) if n.startswith(STAGING_PREFIX)]


def test_a_failed_run_keeps_and_lists_the_previous_outputs(tmp_path):
    (tmp_path / "surface.stl").write_text("old")
    (tmp_path / "report.json").write_text(json.dumps({"outputs": [str(tmp_path / "surface.stl")]}))
    with OutputDir(str(tmp_path)) as out:
        (tmp_path / os.path.basename(out.staging) / "rejected.geojson").write_text("{}")

        def writer(path, finals, previous):
            json.dump({"status": "failed", "outputs": finals, "previous_outputs": previous}, open(path, "w"))
        out.commit(writer, finished=False)
    rep = json.loads((tmp_path / "report.json").read_text())
    assert rep["outputs"] == [str(tmp_path / "rejected.geojson")]
    assert rep["previous_outputs"] == [str(tmp_path / "surface.stl")]
    assert (tmp_path / "surface.stl").read_text() == "old"


def test_an_out_that_is_a_file_is_a_clear_error(tmp_path):
    f = tmp_path / "afile"
    f.write_text("x")
    with pytest.raises(CitySeamError, match="exists and is not a folder"):
        with OutputDir(str(f)):
            pass


def _tiny_config(tmp_path, formats):
    p = tmp_path / "tiny.toml"
    p.write_text(textwrap.dedent(f"""
        [project]
        name = "tiny"
        [footprints]
        path = "{OKC_SHP}"
        height_field = "AVGHT_M"
        clip = [634200, 3925700, 634400, 3925900]
        [terrain]
        near_edge = 8.0
        max_edge = 40.0
        [domain]
        enabled = false
        [output]
        formats = {json.dumps(formats)}
    """))
    return str(p)


def _cli(args):
    env = dict(os.environ, PYTHONPATH=os.path.join(ROOT, "lib"))
    return subprocess.run([sys.executable, "-m", "cityseam"] + args, capture_output=True, text=True, env=env,
                          timeout=300)


def test_a_rerun_with_fewer_formats_removes_its_own_stale_outputs_and_reports_them(tmp_path):
    out = tmp_path / "out"
    r = _cli(["run", _tiny_config(tmp_path, ["stl", "obj"]), "--out", str(out)])
    assert r.returncode == 0, r.stderr
    assert (out / "tiny_buildings.obj").exists()
    (out / "mine.txt").write_text("keep me")
    r = _cli(["run", _tiny_config(tmp_path, ["stl"]), "--out", str(out)])
    assert r.returncode == 0, r.stderr
    rep = json.loads((out / "report.json").read_text())
    assert not (out / "tiny_buildings.obj").exists()
    assert {"path": str(out / "tiny_buildings.obj"), "action": "removed"} in rep["stale_outputs"]
    assert (out / "mine.txt").read_text() == "keep me"
    # every output in the folder is listed, and everything listed is there
    listed = {os.path.basename(p) for p in rep["outputs"]}
    present = {n for n in os.listdir(out) if not n.startswith(".")} - {"mine.txt", "report.json"}
    assert listed == present
    assert "surface.patches.txt" in listed or not (out / "surface.patches.txt").exists()
    assert not [f for _, _, fs in os.walk(out) for f in fs if ".part" in f]


def test_a_run_into_a_folder_another_run_holds_exits_1_and_writes_nothing(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    (out / "report.json").write_text('{"status": "ok", "outputs": []}')
    holder = textwrap.dedent(f"""
        import sys, time
        sys.path.insert(0, {os.path.join(ROOT, "lib")!r})
        from cityseam.core.outdir import OutputDir
        with OutputDir({str(out)!r}):
            print("locked", flush=True)
            time.sleep(60)
    """)
    proc = subprocess.Popen([sys.executable, "-c", holder], stdout=subprocess.PIPE, text=True)
    try:
        assert proc.stdout.readline().strip() == "locked"
        r = _cli(["run", _tiny_config(tmp_path, ["stl"]), "--out", str(out)])
    finally:
        proc.kill()
        proc.wait()
    assert r.returncode == 1, r.stderr
    assert "another cityseam run is writing into this folder" in r.stderr and "Traceback" not in r.stderr
    assert (out / "report.json").read_text() == '{"status": "ok", "outputs": []}'
    assert sorted(n for n in os.listdir(out) if not n.startswith(STAGING_PREFIX)) == [LOCK_NAME, "report.json"]
