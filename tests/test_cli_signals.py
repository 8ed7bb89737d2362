"""The CLI under misuse: a usage error is bad input (exit 1)."""
import os
import subprocess
import sys

import pytest
from conftest import ROOT

CLI = [sys.executable, "-m", "cityseam"]


@pytest.mark.parametrize("args,message", [
    (["run"], "the following arguments are required: config"),
    (["mesh", "x.toml"], "invalid choice: 'mesh'"),
    (["run", "x.toml", "--outdir", "o"], "unrecognized arguments: --outdir"),
    ([], "the following arguments are required: command"),
], ids=["missing-config", "unknown-command", "unknown-option", "no-command"])
def test_a_usage_error_is_bad_input_with_exit_1(args, message):
    r = subprocess.run(CLI + args, capture_output=True, text=True, timeout=60,
                       env=dict(os.environ, PYTHONPATH=os.path.join(ROOT, "lib")))
    assert r.returncode == 1
    assert r.stderr.startswith("usage: cityseam") and message in r.stderr
