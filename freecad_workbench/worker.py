"""Run long library stages in a QThread, with progress bar, log, elapsed time and Cancel.

The GUI thread plans the stages (:func:`objects.base.plan`), the worker thread runs them on plain
data (:func:`objects.base.run_steps`, no document access), and when it has finished the GUI
thread recomputes the document, which only applies the fresh results to the objects.
Library errors end as one clear message box; "Show Details" holds the per-feature report.
"""
import time
import traceback

import FreeCAD
from PySide import QtCore, QtGui  # FreeCAD's shim: widgets live in QtGui on Qt5 and Qt6

from cityseam.core.model import Cancelled, CancelToken, CitySeamError

from .objects import base


class _Thread(QtCore.QThread):
    """Runs the planned steps; reports through queued signals."""

    progressed = QtCore.Signal(str, float)
    failed = QtCore.Signal(str, str, bool)  # message, details, cancelled

    def __init__(self, steps, token, parent=None):
        super().__init__(parent)
        self.steps = steps
        self.token = token

    def run(self):
        try:
            base.run_steps(self.steps, self._progress, self.token)
        except Cancelled as exc:
            self.failed.emit(str(exc), "", True)
        except CitySeamError as exc:
            self.failed.emit(str(exc), "", False)
        except Exception as exc:  # an internal error: show it with its traceback
            self.failed.emit(f"internal error: {type(exc).__name__}: {exc}", traceback.format_exc(), False)

    def _progress(self, message, fraction):
        self.progressed.emit(str(message), float(fraction))
        self.token.check()


class WorkerWidget(QtGui.QWidget):
    """Progress bar, elapsed time, log and Cancel button; embeddable in a task panel."""

    def __init__(self, parent=None):
        super().__init__(parent)
        self.setWindowTitle("Run")
        lay = QtGui.QVBoxLayout(self)
        row = QtGui.QHBoxLayout()
        self.bar = QtGui.QProgressBar()
        self.bar.setRange(0, 1000)
        self.bar.setFormat("%p %")
        self.elapsed = QtGui.QLabel("")
        self.elapsed.setMinimumWidth(60)
        self.cancel_button = QtGui.QPushButton("Cancel")
        self.cancel_button.setEnabled(False)
        self.cancel_button.setToolTip("stop the running stage at the next checkpoint")
        row.addWidget(self.bar, 1)
        row.addWidget(self.elapsed)
        row.addWidget(self.cancel_button)
        lay.addLayout(row)
        self.status = QtGui.QLabel("Ready.")
        self.status.setWordWrap(True)
        lay.addWidget(self.status)
        self.log = QtGui.QPlainTextEdit()
        self.log.setReadOnly(True)
        self.log.setMaximumBlockCount(2000)
        self.log.setMinimumHeight(90)
        lay.addWidget(self.log)

    def append(self, text):
        try:
            self.log.appendPlainText(text)
        except RuntimeError:  # the panel was closed: Qt deleted the widget (FreeCAD 1.0 does at once)
            pass


class JobRunner(QtCore.QObject):
    """Plans and runs the stages for one target object, then recomputes and reports.

    ``on_done(ok: bool)`` is called in the GUI thread at the end.
    """

    def __init__(self, widget: WorkerWidget, on_done=None, parent=None):
        super().__init__(parent)
        self.widget = widget
        self.on_done = on_done
        self.thread = None
        self.token = None
        self.target = None
        self.history = []  # the log lines (kept after the panel is closed)
        self.outcome = None  # None while pending or running; then True (done) or False (failed/cancelled)
        self._steps = []
        self.t0 = 0.0
        self._last_msg = ""
        self.timer = QtCore.QTimer(self)
        self.timer.setInterval(250)
        self.timer.timeout.connect(self._tick)
        widget.cancel_button.clicked.connect(self.cancel)

    def _log(self, text):
        self.history.append(text)
        self.widget.append(text)

    @property
    def running(self) -> bool:
        return self.thread is not None

    def start(self, target, force: bool = False) -> bool:
        """Start the stages ``target`` needs. Returns False (after telling the user) on a config error."""
        if self.running:
            return False
        self.outcome = None
        self.target = target
        self.widget.log.clear()
        try:
            steps = base.plan_all(target, force=force)
        except CitySeamError as exc:
            self._finish(False, str(exc), self._details(target))
            return False
        self.t0 = time.monotonic()
        self._steps = steps
        if not steps:
            self._log("Everything is up to date; applying.")
            self._recompute_and_finish()
            return True
        self._log("Stages to run: " + ", ".join(s.label for s in steps))
        self.token = CancelToken()
        self.thread = _Thread(steps, self.token)
        self.thread.progressed.connect(self._progress)
        self.thread.failed.connect(self._failed)
        self.thread.finished.connect(self._thread_finished)
        self._error = None
        self.widget.cancel_button.setEnabled(True)
        self.widget.bar.setValue(0)
        self.widget.status.setText("Running...")
        self.timer.start()
        self.thread.start()
        return True

    def cancel(self):
        if self.running and self.token is not None:  # a finished run (its panel maybe closed) has nothing to stop
            self.token.cancel()
            self._log("Cancelling at the next checkpoint...")
            self.widget.cancel_button.setEnabled(False)

    def _tick(self):
        self.widget.elapsed.setText(f"{time.monotonic() - self.t0:6.1f} s")

    def _progress(self, message, fraction):
        self.widget.bar.setValue(int(1000 * max(0.0, min(1.0, fraction))))
        self.widget.status.setText(message)
        if message != self._last_msg:
            self._last_msg = message
            self._log(f"[{time.monotonic() - self.t0:7.1f} s] {message}")

    def _failed(self, message, details, cancelled):
        self._error = (message, details, cancelled)

    def _thread_finished(self):
        self.timer.stop()
        self._tick()
        self.thread.wait()
        self.thread = None
        self.widget.cancel_button.setEnabled(False)
        if self._error is not None:
            message, details, cancelled = self._error
            if cancelled:
                self.widget.status.setText("Cancelled.")
                self._log("Cancelled; the document was not changed.")
                self.outcome = False
                if self.on_done:
                    self.on_done(False)
                return
            self._finish(False, message, (details + "\n" if details else "") + self._details(self.target))
            return
        self._recompute_and_finish()

    def _recompute_and_finish(self):
        doc = self.target.Document
        self.widget.status.setText("Updating the document...")
        QtGui.QApplication.processEvents()
        for step in self._steps:
            step.obj.touch()  # the fresh results must reach the objects (applying is cheap)
        t0 = time.monotonic()
        doc.recompute()
        self._log(f"Document updated in {time.monotonic() - t0:.1f} s.")
        errors = [o for o in base.chain(self.target) if str(o.Status).startswith("error")]
        if errors:
            o = errors[0]
            self._finish(False, f"{o.Label}: {str(o.Status)[len('error: '):]}", self._details(self.target))
            return
        self.widget.bar.setValue(1000)
        self._tick()
        self.widget.status.setText(f"Done in {time.monotonic() - self.t0:.1f} s.")
        self._log("Done.")
        self._finish(True)

    def _finish(self, ok, message="", details=""):
        if not ok:
            self.widget.status.setText("Failed: " + message.splitlines()[0] if message else "Failed.")
            self._log(message)
            show_error(message, details)
        self.outcome = bool(ok)
        if self.on_done:
            self.on_done(ok)

    @staticmethod
    def _details(target) -> str:
        return report_text(target) if target is not None else ""


def report_text(target) -> str:
    """A plain-text report of every stage upstream of ``target``, with the per-feature records."""
    import json

    lines = []
    for o in base.chain(target):
        lines.append(f"== {o.Label} ({o.Proxy.NOUN}): {o.Status or 'not run'}")
        if o.Report:
            lines.append(o.Report)
        if "FeatureReport" in o.PropertiesList and o.FeatureReport:
            try:
                records = json.loads(o.FeatureReport)
            except ValueError:
                records = []
            lines.append(f"-- {len(records)} repaired or rejected features:")
            for r in records:
                lines.append(f"  {r.get('id')}: {r.get('status')}: {'; '.join(r.get('reasons', []))}")
    return "\n".join(lines)


def show_error(message: str, details: str = "") -> None:
    """One clear message; the reports (per feature) behind 'Show Details...'."""
    FreeCAD.Console.PrintError(f"CitySeam: {message}\n")
    if not FreeCAD.GuiUp:
        return
    import FreeCADGui
    box = QtGui.QMessageBox(FreeCADGui.getMainWindow())
    box.setIcon(QtGui.QMessageBox.Critical)
    box.setWindowTitle("CitySeam")
    first, _, rest = message.partition("\n")
    box.setText(first)
    if rest:
        box.setInformativeText(rest)
    if details:
        box.setDetailedText(details)
    box.setStandardButtons(QtGui.QMessageBox.Ok)
    box.setModal(False)
    box.show()
