"""The library and the workbench stay clean under the project's ruff configuration (pyproject.toml)."""
import os
import subprocess
import sys

from conftest import ROOT


def test_ruff_finds_nothing_in_lib_and_the_workbench():
    r = subprocess.run([sys.executable, "-m", "ruff", "check", "lib", "freecad_workbench"], cwd=ROOT,
                       capture_output=True, text=True, env=dict(os.environ, NO_COLOR="1"), timeout=120)
    assert r.returncode == 0, r.stdout + r.stderr
