"""Run scripts inside FreeCAD (freecadcmd or the GUI under Xvfb) for the workbench tests.

Each run gets its own FreeCAD user folder whose Mod/CitySeam links to this checkout, so the
tests exercise this checkout as an installed workbench and never touch the user's settings.
"""
import json
import os
import shutil
import subprocess

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SCRIPTS = os.path.join(ROOT, "tests", "gui_scripts")
OKC_TOML = os.path.join(ROOT, "samples", "okc", "okc.toml")


def freecad_home(tmp_path) -> str:
    home = os.path.join(str(tmp_path), "fchome")
    os.makedirs(os.path.join(home, "Mod"), exist_ok=True)
    link = os.path.join(home, "Mod", "CitySeam")
    if not os.path.exists(link):
        os.symlink(ROOT, link)
    return home


def run_freecad(tmp_path, script, env_extra, gui=False, timeout=600):
    """Run ``script`` in freecadcmd (or the GUI under Xvfb); returns (CompletedProcess, result dict)."""
    result_path = os.path.join(str(tmp_path), "result.json")
    env = dict(os.environ)
    env.update({"FREECAD_USER_HOME": freecad_home(tmp_path), "QTWEBENGINE_CHROMIUM_FLAGS": "--no-sandbox"})
    env.update(env_extra)
    env.setdefault("CITYSEAM_APP_RESULT", result_path)
    env.setdefault("CITYSEAM_GUI_RESULT", result_path)
    if gui:
        cmd = ["xvfb-run", "-a", "-s", "-screen 0 1280x900x24 -dpi 96", "freecad", script]  # 96 dpi: no Qt scaling
    else:
        cmd = ["freecadcmd", script]
    proc = subprocess.run(cmd, env=env, cwd=str(tmp_path), capture_output=True, text=True, timeout=timeout)
    data = None
    if os.path.exists(result_path):
        with open(result_path) as fh:
            data = json.load(fh)
    return proc, data


def freecad_major_minor() -> tuple:
    """(major, minor) of the FreeCAD these tests run, from its Debian package (e.g. (0, 20), (1, 0))."""
    try:
        out = subprocess.run(["dpkg-query", "-W", "-f=${Version}", "freecad-python3"], capture_output=True,
                             text=True, timeout=30).stdout
        major, minor = out.split("+")[0].split(".")[:2]
        return int(major), int(minor)
    except (OSError, ValueError, subprocess.SubprocessError):
        return (0, 0)


def have(program: str) -> bool:
    return shutil.which(program) is not None


def library_stages() -> set:
    """The pipeline stages this library already has."""
    from cityseam import pipeline
    return {n for n in ("stage_domain", "stage_surface", "stage_close", "stage_volume_mesh", "stage_export")
            if hasattr(pipeline, n)}
