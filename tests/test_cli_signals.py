"""The CLI under signals and misuse: SIGTERM and Ctrl-C stop a run cleanly (the child job killed, the temporary
folder removed, report.json written) with exit 143 / 130; a closed stdout ends quietly with 141; a usage error is
bad input (exit 1)."""
import json
import os
import re
import signal
import subprocess
import sys

import pytest
from conftest import OKC_TOML, ROOT
from test_child import _alive, _env, _gone_within, _start_parent

CLI = [sys.executable, "-m", "cityseam"]


@pytest.fixture
def reaper():
    """Kill whatever a failed test left running."""
    pids = []
    yield pids
    for pid in pids:
        if _alive(pid):
            os.kill(pid, signal.SIGKILL)


def _stopped_run(tmp_path, reaper, stop):
    """Start ``cityseam run`` (tests/childjobs.py cli: stand-in stages, a sleeping volume mesh child) in its own
    process group like a terminal's foreground job, call ``stop(parent)`` once the child runs, and return
    (exit code, stderr, child pid, child folder, report)."""
    out = tmp_path / "out"
    parent, child, workdir = _start_parent(["cli", OKC_TOML, str(out)], tmp_path, start_new_session=True)
    reaper += [parent.pid, child]
    assert os.path.basename(workdir).startswith(f"cityseam-netgen-{parent.pid}-")  # the pipeline's folder
    stop(parent)
    rc = parent.wait(10)
    stderr = parent.stderr.read()
    report = json.loads((out / "report.json").read_text())
    return rc, stderr, child, workdir, report


def test_sigterm_stops_the_run_like_ctrl_c_and_exits_143(tmp_path, reaper):
    rc, stderr, child, workdir, report = _stopped_run(tmp_path, reaper, lambda p: p.send_signal(signal.SIGTERM))
    assert rc == 143
    assert stderr.strip() == "cityseam: terminated (SIGTERM)"
    assert _gone_within(child, 3.0)
    assert not os.path.exists(workdir)
    assert not [n for n in os.listdir(tmp_path) if n.startswith("cityseam-")]
    assert report["status"] == "cancelled" and report["error"] == "Terminated: stopped by SIGTERM"


def test_ctrl_c_in_a_terminal_is_handled_once_by_the_cli_and_exits_130(tmp_path, reaper):
    """SIGINT to the whole process group, as a terminal sends it: the child ignores it, the CLI cleans up."""
    rc, stderr, child, workdir, report = _stopped_run(tmp_path, reaper,
                                                      lambda p: os.killpg(p.pid, signal.SIGINT))
    assert rc == 130
    assert stderr.strip() == "cityseam: interrupted"
    assert _gone_within(child, 3.0)
    assert not os.path.exists(workdir)
    assert not [n for n in os.listdir(tmp_path) if n.startswith("cityseam-")]
    assert report["status"] == "cancelled" and report["error"].startswith("KeyboardInterrupt")


def _run_into_closed_pipe(args):
    """Run the CLI with stdout a pipe whose reader has gone (``| head -1`` once head has exited)."""
    r, w = os.pipe()
    os.close(r)
    try:
        return subprocess.run(CLI + args, stdout=w, stderr=subprocess.PIPE, text=True, timeout=60,
                              env=dict(os.environ, PYTHONPATH=os.path.join(ROOT, "lib")))
    finally:
        os.close(w)


@pytest.mark.parametrize("args", [["check", OKC_TOML], ["--help"]], ids=["check", "help"])
def test_a_closed_stdout_ends_quietly_with_141(args):
    r = _run_into_closed_pipe(args)
    assert "Traceback" not in r.stderr and "Error" not in r.stderr and "Exception" not in r.stderr
    # progress lines only: "[stage] NN%" and an optional message
    assert all(re.fullmatch(r"\[[^\]]+\] +\d+%( .*)?", line) for line in r.stderr.splitlines()), r.stderr
    assert r.returncode == 141


def test_head_1_shows_the_first_line_and_no_traceback():
    r = subprocess.run(f"{sys.executable} -m cityseam check {OKC_TOML} | head -1", shell=True, capture_output=True,
                       text=True, env=dict(os.environ, PYTHONPATH=os.path.join(ROOT, "lib")), timeout=60)
    assert r.stdout.startswith("footprints: ") and r.stdout.count("\n") == 1
    assert "Traceback" not in r.stderr and "BrokenPipe" not in r.stderr


@pytest.mark.parametrize("args,message", [
    (["run"], "the following arguments are required: config"),
    (["mesh", "x.toml"], "invalid choice: 'mesh'"),
    (["run", "x.toml", "--outdir", "o"], "unrecognized arguments: --outdir"),
    ([], "the following arguments are required: command"),
], ids=["missing-config", "unknown-command", "unknown-option", "no-command"])
def test_a_usage_error_is_bad_input_with_exit_1(args, message):
    r = subprocess.run(CLI + args, capture_output=True, text=True, env=_env(ROOT), timeout=60)
    assert r.returncode == 1
    assert r.stderr.startswith("usage: cityseam") and message in r.stderr


def test_main_restores_the_sigterm_handler_it_replaced(tmp_path):
    from cityseam import cli

    before = signal.getsignal(signal.SIGTERM)
    assert cli.main(["check", str(tmp_path / "missing.toml")]) == cli.EXIT_INPUT
    assert signal.getsignal(signal.SIGTERM) is before
