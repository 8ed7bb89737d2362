"""Wind study: its task panel ([study] settings, the Export's [case] processors, jobs, the map and its
legend), the Solve panel (the worker running cityseam.study.solve, then the comfort maps) and the
CitySeam_Study / CitySeam_Solve commands.
"""
import traceback

import FreeCAD
import FreeCADGui
from PySide import QtCore, QtGui

import freecad_workbench
from cityseam.core.model import Cancelled, CancelToken, CitySeamError
from freecad_workbench import worker

from .base import TaskPanel as _Base
from .base import buttons


def _ref(obj):
    return f"App.getDocument({obj.Document.Name!r}).getObject({obj.Name!r})"


class _CallThread(QtCore.QThread):
    """Runs ``job(progress, cancel)`` (plain data, no document access); reports through queued signals."""

    progressed = QtCore.Signal(str, float)
    failed = QtCore.Signal(str, str, bool)  # message, details, cancelled

    def __init__(self, job, token, parent=None):
        super().__init__(parent)
        self.job, self.token, self.result = job, token, None

    def run(self):
        try:
            self.result = self.job(self._progress, self.token)
        except Cancelled as exc:
            self.failed.emit(str(exc), "", True)
        except CitySeamError as exc:
            self.failed.emit(str(exc), "", False)
        except Exception as exc:  # an internal error: show it with its traceback
            self.failed.emit(f"internal error: {type(exc).__name__}: {exc}", traceback.format_exc(), False)

    def _progress(self, message, fraction):
        self.progressed.emit(str(message), float(fraction))
        self.token.check()


class CallRunner(worker.JobRunner):
    """The worker's progress bar, log, timer and Cancel for one plain function instead of the planned stages.

    ``start_job(job, apply)``: ``job(progress, cancel)`` runs in a thread; ``apply(result)`` then runs in
    the GUI thread (it may change the document) unless the job failed or was cancelled.
    """

    def start_job(self, job, apply, label: str) -> bool:
        import time

        if self.running:
            return False
        self.outcome, self.target, self._steps, self._error = None, None, [], None
        self._apply, self._result = apply, None
        self.widget.log.clear()
        self._log(label)
        self.t0 = time.monotonic()
        self.token = CancelToken()
        self.thread = _CallThread(job, self.token)
        self.thread.progressed.connect(self._progress)
        self.thread.failed.connect(self._failed)
        self.thread.finished.connect(self._thread_finished)
        self.widget.cancel_button.setEnabled(True)
        self.widget.bar.setValue(0)
        self.widget.status.setText("Running...")
        self.timer.start()
        self.thread.start()
        return True

    def _thread_finished(self):
        self._result = self.thread.result if self.thread is not None else None
        super()._thread_finished()

    def _recompute_and_finish(self):  # the base runner's last step: here, apply the job's result
        import time

        try:
            self._apply(self._result)
        except CitySeamError as exc:
            self._finish(False, str(exc))
            return
        self.widget.bar.setValue(1000)
        self._tick()
        self.widget.status.setText(f"Done in {time.monotonic() - self.t0:.1f} s.")
        self._log("Done.")
        self._finish(True)


def legend_rows(obj) -> list:
    """[(hex colour, name, area text)] of the study's map legend."""
    rows = []
    for line in getattr(obj, "Legend", []) or []:
        parts = line.split("\t")
        if len(parts) == 3:
            rows.append(tuple(parts))
    return rows


class LegendWidget(QtGui.QGroupBox):
    """The map's legend: a colour swatch, the class name and its share of the mapped area per row."""

    def __init__(self, obj, parent=None):
        super().__init__("Comfort map", parent)
        self.setObjectName("CitySeamStudyLegend")
        self.obj = obj
        self.grid = QtGui.QGridLayout(self)
        self.refresh()

    def refresh(self):
        while self.grid.count():
            item = self.grid.takeAt(0)
            if item.widget() is not None:
                item.widget().deleteLater()
        obj = self.obj
        rows = legend_rows(obj)
        if not rows:
            self.grid.addWidget(QtGui.QLabel("Not solved yet: Solve runs the cases, then the comfort maps."), 0, 0)
            return
        title = QtGui.QLabel(f"{obj.Map}: {obj.MapCells} cells of {obj.Resolution:g} m at {obj.Height:g} m "
                             "above the terrain (share of the mapped area)")
        title.setWordWrap(True)
        self.grid.addWidget(title, 0, 0, 1, 3)
        for i, (color, name, area) in enumerate(rows, start=1):
            swatch = QtGui.QLabel()
            swatch.setObjectName("CitySeamLegendSwatch")
            swatch.setFixedSize(28, 16)
            swatch.setStyleSheet(f"background-color: {color}; border: 1px solid #555;")
            self.grid.addWidget(swatch, i, 0)
            self.grid.addWidget(QtGui.QLabel(name), i, 1)
            self.grid.addWidget(QtGui.QLabel(area), i, 2)
        if obj.CaseSummary:
            cases = QtGui.QLabel("\n".join(obj.CaseSummary))
            cases.setWordWrap(True)
            self.grid.addWidget(cases, len(rows) + 1, 0, 1, 3)


def _map_combo(obj, on_change):
    combo = QtGui.QComboBox()
    combo.setObjectName("CitySeamStudyMap")
    combo.addItems(list(obj.getEnumerationsOfProperty("Map") or []))
    combo.setCurrentIndex(max(0, combo.findText(obj.Map)))
    combo.setToolTip(obj.getDocumentationOfProperty("Map"))

    def changed(_index):
        text = combo.currentText()
        if text and text != obj.Map:
            FreeCADGui.doCommand(f"{_ref(obj)}.Map = {text!r}")
            on_change()
    combo.currentIndexChanged.connect(changed)
    return combo


class TaskPanel(_Base):
    """[study] settings (OK writes the cases in the worker), processors and jobs, the map and its legend."""

    TITLE = "Wind study"
    ICON = "CitySeam_Study"

    def add_extras(self, settings):
        obj = self.obj
        box = QtGui.QGroupBox("Solve")
        grid = QtGui.QGridLayout(box)
        self.processors = QtGui.QSpinBox()
        self.processors.setRange(1, 4096)
        export = obj.Source
        self.processors.setValue(int(getattr(export, "Processors", 1)) if export is not None else 1)
        self.processors.setEnabled(export is not None)
        from cityseam import config as cs_config
        self.processors.setToolTip(f"[case] processors (on {export.Label if export else 'the Export'}): "
                                   f"{cs_config.SCHEMA['case']['processors'].doc}")
        self.jobs = QtGui.QSpinBox()
        self.jobs.setRange(0, 1024)
        self.jobs.setValue(int(obj.Jobs))
        self.jobs.setSpecialValueText("auto")
        self.jobs.setToolTip(obj.getDocumentationOfProperty("Jobs"))
        grid.addWidget(QtGui.QLabel("Processors per case"), 0, 0)
        grid.addWidget(self.processors, 0, 1)
        grid.addWidget(QtGui.QLabel("Cases at a time"), 1, 0)
        grid.addWidget(self.jobs, 1, 1)
        settings.extra.addWidget(box)
        self.legend = LegendWidget(obj)
        self.map_combo = _map_combo(obj, self.legend.refresh)
        settings.extra.addWidget(self.map_combo)
        settings.extra.addWidget(self.legend)

    def accept(self):
        if not self.runner.running:
            export = self.obj.Source
            if export is not None and int(export.Processors) != self.processors.value():
                FreeCADGui.doCommand(f"{_ref(export)}.Processors = {self.processors.value()}")
            if int(self.obj.Jobs) != self.jobs.value():
                FreeCADGui.doCommand(f"{_ref(self.obj)}.Jobs = {self.jobs.value()}")
        return super().accept()


class SolvePanel:
    """Brings the study's cases up to date (the stages, in the worker), solves them with
    cityseam.study.solve (progress per case from the solver's residuals, Cancel stops the solvers),
    writes the comfort maps and shows the map with its legend."""

    def __init__(self, study):
        self.obj = study
        self.worker_widget = worker.WorkerWidget()
        self.worker_widget.setWindowTitle(f"CitySeam: solve {study.Label}")
        self.stages = worker.JobRunner(self.worker_widget, self._staged)
        self.runner = CallRunner(self.worker_widget, self._solved)
        self.legend = LegendWidget(study)
        self.legend.setWindowTitle("Comfort map")
        self.map_combo = _map_combo(study, self.legend.refresh)
        holder = QtGui.QWidget()
        holder.setWindowTitle("Comfort map")
        lay = QtGui.QVBoxLayout(holder)
        lay.addWidget(self.map_combo)
        lay.addWidget(self.legend)
        self.form = [self.worker_widget, holder]
        self.outcome = None  # None while running; then True (solved and shown) or False
        QtCore.QTimer.singleShot(0, lambda: self.stages.start(self.obj))

    def _staged(self, ok):
        if not ok:
            self.outcome = False
            return
        from freecad_workbench.objects import study as cs_study
        outdir = cs_study.outdir_of(self.obj)
        FreeCADGui.doCommand(f"# CitySeam: Solve runs cityseam.study.solve in a worker thread; headless: "
                             f"cs_study.solve({_ref(self.obj)})")
        self.runner.start_job(cs_study.solve_job(outdir, int(self.obj.Jobs)), self._apply,
                              f"Solving the {len(self.obj.Cases)} cases of {outdir}/study")

    def _apply(self, result):
        FreeCADGui.doCommand("from freecad_workbench.objects import study as cs_study")
        FreeCADGui.doCommand(f"cs_study.load_solution({_ref(self.obj)})")
        rep = result["solve"]
        for name, c in sorted(rep["cases"].items()):
            self.runner._log(f"{name}: {c['status']}, {c['iterations']} iterations, {c['wall_s']:.1f} s")
            if c["status"] == "failed":
                self.runner._log(c.get("log_tail", ""))
        if rep["status"] != "ok":
            raise CitySeamError(f"{len(rep.get('failed', []))} of {len(rep['cases'])} cases failed: "
                                f"{', '.join(rep.get('failed', []))} (the log's tail is in the panel)")

    def _solved(self, ok):
        self.outcome = bool(ok)
        self.map_combo.blockSignals(True)
        self.map_combo.clear()
        self.map_combo.addItems(list(self.obj.getEnumerationsOfProperty("Map") or []))
        self.map_combo.setCurrentIndex(max(0, self.map_combo.findText(self.obj.Map)))
        self.map_combo.blockSignals(False)
        self.legend.refresh()
        if ok:
            show_over_site(self.obj)

    def getStandardButtons(self):
        return buttons("Close")

    def reject(self):
        for r in (self.stages, self.runner):
            if r.running:
                r.cancel()
                return False
        return True


def show_over_site(study):
    """Show the map over the site: the study and the seamless surface, not the domain's closed boundary."""
    from freecad_workbench.objects import base
    for o in base.chain(study):
        if getattr(o, "ViewObject", None) is not None and o.Proxy.NOUN in ("domain", "closure", "volume_mesh",
                                                                           "surface"):
            o.ViewObject.Visibility = o.Proxy.NOUN == "surface"
    study.ViewObject.Visibility = True


class _Command:
    """Command base of the study commands (commands.py lists them; this module does not import it at load)."""

    NAME, ICON, MENU, TIP = "", "CitySeam", "", ""

    def GetResources(self):
        return {"Pixmap": freecad_workbench.icon(self.ICON), "MenuText": self.MENU, "ToolTip": self.TIP}


class StudyCommand(_Command):
    NAME, ICON = "CitySeam_Study", "CitySeam_Study"
    MENU = "Wind study"
    TIP = ("A wind-rose study: one OpenFOAM case per wind direction ([study] directions or sectors) from the "
           "site's mesh, then Solve and the pedestrian comfort map")

    def IsActive(self):
        from freecad_workbench import commands
        return FreeCAD.ActiveDocument is not None and commands.find("export") is not None

    def Activated(self):
        from freecad_workbench import commands
        st = commands.find("study")
        if st is None:
            ex = commands.find("export")
            FreeCADGui.doCommand("from freecad_workbench.objects import study as cs_study")
            FreeCADGui.doCommand(f"cs_st = cs_study.make_study(App.ActiveDocument, {_ref(ex)}, "
                                 f"seed={commands.seed_for('study')!r})")
            st = commands.find("study")
        commands._open_panel(st)


class SolveCommand(_Command):
    NAME, ICON = "CitySeam_Solve", "CitySeam_Solve"
    MENU = "Solve wind study"
    TIP = ("Run the study's OpenFOAM cases (K at a time, each on [case] processors MPI ranks) in the background, "
           "then write the comfort maps and show the map over the site")

    def IsActive(self):
        from freecad_workbench import commands
        return FreeCAD.ActiveDocument is not None and commands.find("study") is not None

    def Activated(self):
        from freecad_workbench import commands
        solve_in_worker(commands.find("study"))


def solve_in_worker(study):
    """Open the Solve panel for ``study`` (it runs at once); returns the panel."""
    if FreeCADGui.Control.activeDialog():
        FreeCADGui.Control.closeDialog()
    panel = SolvePanel(study)
    FreeCADGui.Control.showDialog(panel)
    return panel
