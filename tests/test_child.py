"""The child-process runner: arrays round-trip, progress arrives, crashes become clear errors, a child never
outlives its parent, and temporary folders do not pile up."""
import os
import signal
import subprocess
import sys
import tempfile
import time

import numpy as np
import pytest

from cityseam.core.child import EXIT_ORPHANED, STALE_AFTER_S, remove_stale_temp_dirs, run_in_child, temp_prefix
from cityseam.core.model import CitySeamError


@pytest.fixture(autouse=True)
def tests_on_child_path(monkeypatch):
    """The child imports the job module from tests/."""
    monkeypatch.setenv("PYTHONPATH", os.path.dirname(os.path.abspath(__file__)))


def test_arrays_round_trip_and_progress():
    seen = []
    out, info = run_in_child("childjobs:double", {"x": np.arange(5.0)}, {"factor": 3},
                             progress=lambda m, f: seen.append((m, f)))
    assert np.array_equal(out["y"], np.arange(5.0) * 3)
    assert info["n"] == 5
    assert ("doubling", 0.5) in seen


def test_crash_in_child_is_reported_with_its_output():
    with pytest.raises(CitySeamError, match="exit code .*\n.*about to crash"):
        run_in_child("childjobs:crash", {}, {})


# --- a child never outlives its parent -------------------------------------------------------------

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
CHILDJOBS = os.path.join(ROOT, "tests", "childjobs.py")


def _alive(pid: int) -> bool:
    """Whether ``pid`` runs (a zombie waiting for pid 1 to reap it has ended)."""
    try:
        with open(f"/proc/{pid}/stat") as fh:
            state = fh.read().rsplit(")", 1)[1].split()[0]
    except (FileNotFoundError, ProcessLookupError):
        return False
    return state != "Z"


def _gone_within(pid: int, seconds: float) -> bool:
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        if not _alive(pid):
            return True
        time.sleep(0.05)
    return not _alive(pid)


def _dead_pid() -> int:
    p = subprocess.Popen(["true"])
    p.wait()
    return p.pid


def _env(tmp_path) -> dict:
    return dict(os.environ, PYTHONPATH=os.pathsep.join([os.path.join(ROOT, "lib"), os.path.join(ROOT, "tests")]),
                TMPDIR=str(tmp_path))


def _start_parent(args, tmp_path, **kw):
    """Start ``python tests/childjobs.py ARGS``; return (process, child pid, child workdir) once the child runs."""
    proc = subprocess.Popen([sys.executable, CHILDJOBS, *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, env=_env(tmp_path), **kw)
    for line in proc.stdout:
        if line.startswith("CHILD "):
            _, pid, cwd = line.split()
            return proc, int(pid), cwd
    proc.wait()
    pytest.fail(f"the parent ended before its child reported: {proc.stderr.read()}")


@pytest.fixture
def reaper():
    """Kill whatever a failed test left running."""
    pids = []
    yield pids
    for pid in pids:
        if _alive(pid):
            os.kill(pid, signal.SIGKILL)


@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGTERM], ids=["SIGKILL", "SIGTERM"])
@pytest.mark.parametrize("kind", ["netgen", "gmsh", "step"])
def test_the_child_job_dies_within_seconds_when_its_parent_is_killed(tmp_path, reaper, kind, sig):
    parent, child, workdir = _start_parent(["parent", "childjobs:sleeper", kind], tmp_path)
    reaper += [parent.pid, child]
    assert _alive(child) and os.path.basename(workdir).startswith(f"cityseam-child-{parent.pid}-")
    os.kill(parent.pid, sig)
    assert parent.wait(5) == -sig
    assert _gone_within(child, 3.0), f"child {child} still runs after its parent got {sig.name}"
    # a parent that dies by a signal cannot clean up: the next run does, once the folder is stale
    assert os.path.isdir(workdir)
    assert remove_stale_temp_dirs(str(tmp_path)) == []
    os.utime(workdir, (time.time() - STALE_AFTER_S - 1,) * 2)
    assert remove_stale_temp_dirs(str(tmp_path)) == [workdir]
    assert not os.path.exists(workdir)


def test_a_child_that_holds_the_gil_in_c_code_still_dies_with_its_parent(tmp_path, reaper):
    parent, child, _ = _start_parent(["parent", "childjobs:gil_holder", "none"], tmp_path)
    reaper += [parent.pid, child]
    time.sleep(0.2)  # well inside the regex by now
    os.kill(parent.pid, signal.SIGKILL)
    parent.wait(5)
    assert _gone_within(child, 3.0)


def _start_child_directly(tmp_path, parent_pid: int):
    """``python -m cityseam.core.child childjobs:sleeper`` started by this test, claiming ``parent_pid``."""
    inp = str(tmp_path / "in.npz")
    np.savez(inp, __params__=np.frombuffer(b'{"seconds": 600}', dtype=np.uint8))
    env = dict(_env(tmp_path), CITYSEAM_CHILD_PARENT=str(parent_pid))
    return subprocess.Popen([sys.executable, "-m", "cityseam.core.child", "childjobs:sleeper", inp,
                             str(tmp_path / "out.npz")], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                            text=True, env=env)


def test_the_child_exits_when_its_parent_pipe_closes_even_while_the_parent_lives(tmp_path, reaper):
    """The portable watchdog alone: this test is the parent, alive, so PR_SET_PDEATHSIG never fires."""
    child = _start_child_directly(tmp_path, os.getpid())
    reaper.append(child.pid)
    assert child.stdout.readline().startswith("PROGRESS 0.0000 CHILD ")
    assert child.poll() is None
    child.stdin.close()
    assert child.wait(3) == EXIT_ORPHANED


def test_a_child_whose_parent_died_before_it_started_exits_at_once(tmp_path, reaper):
    child = _start_child_directly(tmp_path, _dead_pid())
    reaper.append(child.pid)
    assert child.wait(5) == EXIT_ORPHANED
    assert child.stdout.read() == ""  # the job never started


def test_the_child_ignores_ctrl_c_and_leaves_it_to_its_parent(tmp_path, reaper):
    child = _start_child_directly(tmp_path, os.getpid())
    reaper.append(child.pid)
    child.stdout.readline()
    child.send_signal(signal.SIGINT)
    time.sleep(0.3)
    assert child.poll() is None
    child.stdin.close()
    child.wait(3)


def test_stale_folders_of_dead_cityseam_processes_are_removed_and_nothing_else(tmp_path):
    dead, old = _dead_pid(), time.time() - STALE_AFTER_S - 60
    made = {}
    for name, kind in [(f"cityseam-child-{dead}-abc_12", "dir"), (f"cityseam-netgen-{dead}-x9", "dir"),
                       (f"cityseam-gmsh-{dead}-q", "dir"),
                       (f"cityseam-child-{os.getpid()}-live", "dir"),      # a live process's folder
                       ("cityseam-child-1234abcd", "dir"),                   # an old-style name without pid
                       (f"cityseam-other-{dead}-abc", "dir"), (f"my-{dead}-abc", "dir"),
                       (f"cityseam-child-{dead}-file", "file"), (f"cityseam-child-{dead}-link", "link")]:
        path = tmp_path / name
        if kind == "dir":
            path.mkdir()
            (path / "in.npz").write_bytes(b"x")
        elif kind == "file":
            path.write_bytes(b"x")
        else:
            path.symlink_to(tmp_path / f"my-{dead}-abc")
        made[name] = path
    fresh = tmp_path / f"cityseam-child-{dead}-fresh"  # dead, but touched a moment ago
    fresh.mkdir()
    for path in made.values():
        os.utime(path, (old, old), follow_symlinks=False)
    removed = remove_stale_temp_dirs(str(tmp_path))
    assert sorted(os.path.basename(p) for p in removed) == sorted(
        [f"cityseam-child-{dead}-abc_12", f"cityseam-netgen-{dead}-x9", f"cityseam-gmsh-{dead}-q"])
    left = sorted(os.listdir(tmp_path))
    assert left == sorted(set(made) - {os.path.basename(p) for p in removed} | {fresh.name})
    assert (tmp_path / f"my-{dead}-abc" / "in.npz").exists()  # the symlink's target is untouched


def test_run_in_child_sweeps_stale_folders_and_removes_its_own(tmp_path, monkeypatch):
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    stale = tmp_path / f"cityseam-child-{_dead_pid()}-old"
    stale.mkdir()
    os.utime(stale, (time.time() - STALE_AFTER_S - 1,) * 2)
    run_in_child("childjobs:double", {"x": np.arange(2.0)}, {"factor": 2})
    assert os.listdir(tmp_path) == []


def test_temporary_folders_carry_the_kind_and_this_process_id():
    assert temp_prefix("netgen") == f"cityseam-netgen-{os.getpid()}-"
    with pytest.raises(ValueError, match="expected one of child, netgen, gmsh"):
        temp_prefix("tmp")
