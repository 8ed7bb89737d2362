"""Validate: run `cityseam validate aij` on a benchmark case in the worker and show the scatter plot.

The validation meshes, solves and samples a whole site of its own (cityseam.validate.run), so it runs
as the `cityseam` command in a child process (QProcess): its log lines feed the worker's log and
progress bar, Cancel sends SIGTERM (the command then stops its solver's process group), and FreeCAD's
own OpenCASCADE never meets the mesher's. The result dialog shows validation.json's scores beside the
acceptance level and the scatter plot (predicted against measured, with the hit band) it wrote.
"""
import json
import os
import re
import sys
import time

import FreeCAD
import FreeCADGui
from PySide import QtCore, QtGui

import freecad_workbench
from freecad_workbench import worker

from .base import buttons

_ITER = re.compile(r"\[solve\] iteration (\d+)/(\d+)")


def python_for_cli() -> str:
    """The interpreter that runs the `cityseam` command: the checkout's .venv, else FreeCAD's Python."""
    venv = os.path.join(freecad_workbench.MOD_DIR, ".venv", "bin", "python")
    if os.path.exists(venv):
        return venv
    exe = os.path.join(os.path.dirname(sys.executable), "python3")
    return exe if os.path.exists(exe) else "python3"


def validate_arguments(case: str, out: str, cells_per_side: int, iterations: int, engine: str = "gmsh") -> list:
    """The argument list of `python -m cityseam validate aij ...` for these settings."""
    return ["-m", "cityseam", "validate", "aij", "--case", case, "--out", out, "--engine", engine,
            "--cells-per-side", str(int(cells_per_side)), "--iterations", str(int(iterations))]


def case_ids() -> list:
    """The AIJ case folders shipped in samples/aij/cases (A first)."""
    from cityseam.validate.run import default_data_dir
    folder = os.path.join(default_data_dir(), "cases")
    return sorted(d for d in os.listdir(folder) if os.path.isdir(os.path.join(folder, d))) if os.path.isdir(folder) \
        else ["A"]


class ProcessRunner(QtCore.QObject):
    """A command in a QProcess with the worker's progress bar, elapsed time, log and Cancel.

    ``on_done(ok: bool)`` is called in the GUI thread at the end; ``outcome`` is None while running.
    """

    def __init__(self, widget: worker.WorkerWidget, on_done=None, parent=None):
        super().__init__(parent)
        self.widget, self.on_done = widget, on_done
        self.proc = None
        self.outcome = None
        self.history = []
        self.cancelled = False
        self.t0 = 0.0
        self._buf = ""
        self.timer = QtCore.QTimer(self)
        self.timer.setInterval(250)
        self.timer.timeout.connect(self._tick)
        widget.cancel_button.clicked.connect(self.cancel)

    @property
    def running(self) -> bool:
        return self.proc is not None

    def _log(self, text):
        self.history.append(text)
        self.widget.append(text)

    def _tick(self):
        self.widget.elapsed.setText(f"{time.monotonic() - self.t0:6.1f} s")

    def start(self, program: str, args: list, env: dict = None) -> bool:
        if self.running:
            return False
        self.outcome, self.cancelled, self._buf = None, False, ""
        self.widget.log.clear()
        self._log(" ".join([program] + args))
        self.proc = QtCore.QProcess(self)
        self.proc.setProcessChannelMode(QtCore.QProcess.MergedChannels)
        penv = QtCore.QProcessEnvironment.systemEnvironment()
        lib = os.path.join(freecad_workbench.MOD_DIR, "lib")
        penv.insert("PYTHONPATH", os.pathsep.join(p for p in (lib, penv.value("PYTHONPATH", "")) if p))
        for k, v in (env or {}).items():
            penv.insert(k, v)
        self.proc.setProcessEnvironment(penv)
        self.proc.readyReadStandardOutput.connect(self._read)
        self.proc.finished.connect(self._finished)
        self.t0 = time.monotonic()
        self.widget.cancel_button.setEnabled(True)
        self.widget.bar.setValue(0)
        self.widget.status.setText("Running...")
        self.timer.start()
        self.proc.start(program, args)
        return True

    def _read(self):
        self._buf += bytes(self.proc.readAllStandardOutput()).decode("utf-8", "replace")
        *lines, self._buf = self._buf.split("\n")
        for line in lines:
            line = line.rstrip()
            if not line:
                continue
            self._log(f"[{time.monotonic() - self.t0:7.1f} s] {line}")
            m = _ITER.search(line)
            if m:  # meshing is about the first fifth, the solver the rest
                frac = 0.2 + 0.75 * int(m.group(1)) / max(1, int(m.group(2)))
            elif line.startswith("[site]"):
                frac = 0.1 if "tetrahedra" not in line else 0.2
            else:
                continue
            self.widget.bar.setValue(int(1000 * frac))
            self.widget.status.setText(line)

    def cancel(self):
        if self.running:
            self.cancelled = True
            self._log("Cancelling: stopping the command and its solver...")
            self.widget.cancel_button.setEnabled(False)
            self.proc.terminate()  # SIGTERM: the command stops its solver's process group first
            QtCore.QTimer.singleShot(15000, self._kill)

    def _kill(self):
        if self.running:
            self.proc.kill()

    def _finished(self, code, _status=None):
        self._read()
        if self._buf.strip():
            self._log(self._buf.strip())
        self.timer.stop()
        self._tick()
        self.proc = None
        self.widget.cancel_button.setEnabled(False)
        ok = code == 0 and not self.cancelled
        if self.cancelled:
            self.widget.status.setText("Cancelled.")
            self._log("Cancelled.")
        elif ok:
            self.widget.bar.setValue(1000)
            self.widget.status.setText(f"Done in {time.monotonic() - self.t0:.1f} s.")
        else:
            tail = "\n".join(self.history[-15:])
            self.widget.status.setText(f"Failed (exit status {code}).")
            worker.show_error(f"cityseam validate failed (exit status {code})", tail)
        self.outcome = ok
        if self.on_done:
            self.on_done(ok)


def read_validation(out: str) -> dict:
    """validation.json of a validation folder (FileNotFoundError / ValueError when there is none)."""
    with open(os.path.join(out, "validation.json")) as fh:
        return json.load(fh)


def score_rows(validation: dict) -> list:
    """[(run, quantity, n, q, FAC2, R, NMSE, FB, accepted)] of a validation.json ('-' where undefined)."""
    from cityseam.validate.run import VELOCITY
    accept = validation.get("acceptance", {}).get("q_velocity", 0.66)

    def f(v, fmt=".2f"):
        return "-" if v is None else format(v, fmt)

    rows = []
    for r in validation.get("runs", []):
        for q, s in r.get("scores", {}).items():
            ok = "" if q not in VELOCITY else ("yes" if (s.get("q") or 0) >= accept else "no")
            rows.append((r["run"], q, str(s.get("n", "")), f(s.get("q")), f(s.get("FAC2")), f(s.get("R")),
                         f(s.get("NMSE"), ".3f"), f(s.get("FB"), "+.3f"), ok))
    return rows


class ResultDialog(QtGui.QDialog):
    """The scores of a validation.json and its scatter plot (one tab per run)."""

    HEADER = ("run", "quantity", "n", "q", "FAC2", "R", "NMSE", "FB", "q >= accept")

    def __init__(self, out: str, parent=None):
        super().__init__(parent or FreeCADGui.getMainWindow())
        self.setObjectName("CitySeamValidationResult")
        validation = read_validation(out)
        self.setWindowTitle(f"CitySeam validation: AIJ case {validation.get('case', '?')}")
        lay = QtGui.QVBoxLayout(self)
        accept = validation.get("acceptance", {}).get("q_velocity", 0.66)
        head = QtGui.QLabel(f"{validation.get('model', '')}. A velocity run is accepted when its hit rate "
                            f"q >= {accept:g} (VDI 3783-9). Folder: {out}")
        head.setWordWrap(True)
        lay.addWidget(head)
        rows = score_rows(validation)
        self.table = QtGui.QTableWidget(len(rows), len(self.HEADER))
        self.table.setHorizontalHeaderLabels(list(self.HEADER))
        for i, row in enumerate(rows):
            for j, text in enumerate(row):
                item = QtGui.QTableWidgetItem(text)
                if j == len(row) - 1 and text == "no":
                    item.setForeground(QtGui.QBrush(QtGui.QColor("#b00020")))
                self.table.setItem(i, j, item)
        self.table.resizeColumnsToContents()
        self.table.setMaximumHeight(40 + 24 * min(len(rows), 7))
        lay.addWidget(self.table)
        self.tabs = QtGui.QTabWidget()
        self.images = []
        for r in validation.get("runs", []):
            path = os.path.join(out, f"scatter_{r['run']}.png")
            label = QtGui.QLabel()
            label.setObjectName("CitySeamScatter")
            pix = QtGui.QPixmap(path)
            if pix.isNull():
                label.setText(f"{path}: no scatter plot")
            else:
                label.setPixmap(pix.scaled(1000, 560, QtCore.Qt.KeepAspectRatio, QtCore.Qt.SmoothTransformation))
            label.setAlignment(QtCore.Qt.AlignCenter)
            scroll = QtGui.QScrollArea()
            scroll.setWidget(label)
            scroll.setWidgetResizable(True)
            self.tabs.addTab(scroll, r["run"])
            self.images.append((path, pix.width(), pix.height()))
        lay.addWidget(self.tabs, 1)
        box = QtGui.QDialogButtonBox(QtGui.QDialogButtonBox.Close)
        box.rejected.connect(self.close)
        lay.addWidget(box)
        self.resize(1060, 820)


def show_result(out: str):
    """Open the result dialog of the validation in ``out`` (non-modal); returns it."""
    dlg = ResultDialog(out)
    dlg.setModal(False)
    dlg.show()
    return dlg


class TaskPanel:
    """Settings of a validation run (case, mesh, iterations, output folder) and the worker running it."""

    def __init__(self, out: str = ""):
        self.settings = QtGui.QWidget()
        self.settings.setWindowTitle("Validate: AIJ benchmark")
        self.settings.setWindowIcon(QtGui.QIcon(freecad_workbench.icon("CitySeam_Validate")))
        form = QtGui.QFormLayout(self.settings)
        self.case = QtGui.QComboBox()
        self.case.addItems(case_ids())
        self.case.setToolTip("the AIJ case folder of samples/aij/cases (cityseam validate aij --case)")
        self.cells = QtGui.QSpinBox()
        self.cells.setRange(2, 200)
        self.cells.setValue(12)
        self.cells.setToolTip("cells along a building side (--cells-per-side): 12 is the validated default, "
                              "4-6 a quick look")
        self.iterations = QtGui.QSpinBox()
        self.iterations.setRange(1, 100000)
        self.iterations.setValue(400)
        self.iterations.setToolTip("simpleFoam iterations (--iterations)")
        self.engine = QtGui.QComboBox()
        self.engine.addItems(["gmsh", "netgen"])
        self.out = QtGui.QLineEdit(out or os.path.join(FreeCAD.getUserAppDataDir(), "CitySeam", "validation_aij"))
        self.out.setToolTip("output folder: validation.json, points.csv, the scatter plot and the error map")
        form.addRow("Case", self.case)
        form.addRow("Cells per side", self.cells)
        form.addRow("Iterations", self.iterations)
        form.addRow("Mesher", self.engine)
        form.addRow("Output folder", self.out)
        self.worker_widget = worker.WorkerWidget()
        self.worker_widget.setWindowTitle("Run")
        self.runner = ProcessRunner(self.worker_widget, self._done)
        self.form = [self.settings, self.worker_widget]
        self.dialog = None

    def getStandardButtons(self):
        return buttons("Ok", "Cancel")

    def arguments(self) -> list:
        return validate_arguments(self.case.currentText() or "A", os.path.abspath(self.out.text()),
                                  self.cells.value(), self.iterations.value(), self.engine.currentText())

    def accept(self):
        if not self.runner.running:
            args = self.arguments()
            FreeCADGui.doCommand(f"# CitySeam: Validate runs: cityseam {' '.join(args[2:])}")
            self.runner.start(python_for_cli(), args)
        return False  # stays open: the log and the result

    def _done(self, ok):
        if ok:
            self.dialog = show_result(os.path.abspath(self.out.text()))

    def reject(self):
        if self.runner.running:
            self.runner.cancel()
            return False
        return True


class ValidateCommand:
    NAME = "CitySeam_Validate"
    MENU = "Validate (AIJ benchmark)..."
    TIP = ("Score CitySeam's mesh and case against the AIJ wind-tunnel measurements (cityseam validate aij): "
           "runs in the background, then shows the scores and the scatter plot")

    def GetResources(self):
        return {"Pixmap": freecad_workbench.icon("CitySeam_Validate"), "MenuText": self.MENU, "ToolTip": self.TIP}

    def IsActive(self):
        return True

    def Activated(self):
        open_panel()


def open_panel(out: str = ""):
    """Open the Validate task panel; returns it."""
    if FreeCADGui.Control.activeDialog():
        FreeCADGui.Control.closeDialog()
    panel = TaskPanel(out)
    FreeCADGui.Control.showDialog(panel)
    return panel
