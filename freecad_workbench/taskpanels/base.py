"""The shared task panel: a settings form generated from the config schema, validated in place
by the library's own rules, plus the worker panel (progress, log, elapsed time, Cancel).

OK writes the changed properties through FreeCADGui.doCommand (so the macro recorder gets
them), then runs the stages in the worker; the panel closes when they have finished.
"""
import re

import FreeCAD
import FreeCADGui
from PySide import QtCore, QtGui

import freecad_workbench
from cityseam import config as cs_config
from freecad_workbench import worker
from freecad_workbench.objects import base

_PROBLEM_KEY = re.compile(r"^\[(\w+)\]\s+(\w+)")
_PROBLEM_SECTION = re.compile(r"^\[(\w+)\]")
ERROR_STYLE = "color: #b00020;"


def buttons(*names) -> int:
    """Standard dialog buttons as the int FreeCAD's task dialogs expect (Qt5 and Qt6 enums)."""
    flags = getattr(QtGui.QDialogButtonBox, names[0])
    for n in names[1:]:
        flags = flags | getattr(QtGui.QDialogButtonBox, n)
    try:
        return int(flags)
    except TypeError:
        return flags.value


def human(key: str) -> str:
    return key.replace("_", " ").capitalize()


class Field:
    """One config key: its editor widget and the in-place message label under it."""

    def __init__(self, section, key, spec, value, on_change, choices_hint=None):
        self.section, self.key, self.spec = section, key, spec
        self.message = QtGui.QLabel("")
        self.message.setStyleSheet(ERROR_STYLE)
        self.message.setWordWrap(True)
        self.message.hide()
        kind = spec.kind
        self.widget = None
        self.editor = None
        if kind == "bool":
            self.editor = QtGui.QCheckBox()
            self.editor.setChecked(bool(value))
            self.editor.toggled.connect(on_change)
        elif kind == "str" and spec.choices:
            self.editor = QtGui.QComboBox()
            self.editor.addItems(list(spec.choices))
            self.editor.setCurrentIndex(max(0, self.editor.findText(str(value))))
            self.editor.currentIndexChanged.connect(on_change)
        elif kind == "int":
            self.editor = QtGui.QSpinBox()
            self.editor.setRange(-1000000, 1000000)
            self.editor.setValue(int(value))
            self.editor.valueChanged.connect(on_change)
        elif kind == "list[str]" and spec.choices:
            self.editor = QtGui.QWidget()
            lay = QtGui.QHBoxLayout(self.editor)
            lay.setContentsMargins(0, 0, 0, 0)
            self.boxes = {}
            for c in spec.choices:
                cb = QtGui.QCheckBox(c)
                cb.setChecked(c in (value or []))
                cb.toggled.connect(on_change)
                lay.addWidget(cb)
                self.boxes[c] = cb
            lay.addStretch(1)
        elif choices_hint is not None:
            self.editor = QtGui.QComboBox()
            self.editor.setEditable(True)
            self.editor.addItems([""] + list(choices_hint))
            self.editor.setEditText(str(value))
            self.editor.editTextChanged.connect(on_change)
        else:
            self.editor = QtGui.QLineEdit(self._text(value))
            self.editor.textChanged.connect(on_change)
            if kind in ("bbox", "point", "list[float]"):
                self.editor.setPlaceholderText("empty, or numbers separated by commas")
        self.widget = self.editor
        if kind == "path":
            self.widget = QtGui.QWidget()
            lay = QtGui.QHBoxLayout(self.widget)
            lay.setContentsMargins(0, 0, 0, 0)
            lay.addWidget(self.editor, 1)
            browse = QtGui.QToolButton()
            browse.setText("...")
            browse.setToolTip("choose a file")
            browse.clicked.connect(self._browse)
            lay.addWidget(browse)
        tip = f"[{section}] {key}: {spec.doc}"
        self.editor.setToolTip(tip)
        self.label = QtGui.QLabel(human(key))
        self.label.setToolTip(tip)

    @staticmethod
    def _text(value):
        if isinstance(value, (list, tuple)):
            return ", ".join(f"{v:g}" if isinstance(v, float) else str(v) for v in value)
        if isinstance(value, float):
            return f"{value:g}"
        return "" if value is None else str(value)

    def _browse(self):
        start = self.editor.text() or FreeCAD.getUserAppDataDir()
        if self.key == "dir":
            path = QtGui.QFileDialog.getExistingDirectory(self.widget, human(self.key), start)
        else:
            path, _ = QtGui.QFileDialog.getOpenFileName(self.widget, human(self.key), start)
        if path:
            self.editor.setText(path)

    def value(self):
        """The typed value, or raise ValueError with a message for the user."""
        kind = self.spec.kind
        if kind == "bool":
            return self.editor.isChecked()
        if kind == "int":
            return int(self.editor.value())
        if kind == "list[str]" and self.spec.choices:
            return [c for c, cb in self.boxes.items() if cb.isChecked()]
        text = (self.editor.currentText() if isinstance(self.editor, QtGui.QComboBox) else self.editor.text()).strip()
        if kind == "float":
            try:
                return float(text)
            except ValueError:
                raise ValueError(f"{text!r} is not a number") from None
        if kind in ("bbox", "point", "list[float]"):
            if not text:
                return []
            try:
                return [float(t) for t in re.split(r"[,\s]+", text) if t]
            except ValueError:
                raise ValueError(f"{text!r}: give numbers separated by commas") from None
        if kind == "list[str]":
            return [t for t in re.split(r"[,\s]+", text) if t]
        return text

    def show_message(self, text):
        self.message.setText(text)
        self.message.setVisible(bool(text))


class SettingsForm:
    """Editors for the config sections an object owns, validated by cityseam.config.from_dict."""

    def __init__(self, obj, title, icon, hints=None):
        self.obj = obj
        self.widget = QtGui.QWidget()
        self.widget.setMinimumWidth(380)  # paths and messages need the room; the dock widens
        self.widget.setWindowTitle(title)
        self.widget.setWindowIcon(QtGui.QIcon(icon))
        outer = QtGui.QVBoxLayout(self.widget)
        self.banner = QtGui.QLabel("")
        self.banner.setWordWrap(True)
        self.banner.setStyleSheet(ERROR_STYLE)
        self.banner.hide()
        outer.addWidget(self.banner)
        self.fields = {}
        self._timer = QtCore.QTimer(self.widget)
        self._timer.setSingleShot(True)
        self._timer.setInterval(300)
        self._timer.timeout.connect(self.validate)
        hints = hints or {}
        for section in obj.Proxy.SECTIONS:
            box = QtGui.QGroupBox(f"[{section}]")
            grid = QtGui.QGridLayout(box)
            row = 0
            for key, spec in cs_config.SCHEMA[section].items():
                f = Field(section, key, spec, base.get_key(obj, section, key), self._changed,
                          hints.get((section, key)))
                grid.addWidget(f.label, row, 0)
                grid.addWidget(f.widget, row, 1)
                grid.addWidget(f.message, row + 1, 1)
                row += 2
                self.fields[(section, key)] = f
            outer.addWidget(box)
        self.extra = QtGui.QVBoxLayout()
        outer.addLayout(self.extra)
        outer.addStretch(1)
        self.validate()

    def _changed(self, *args):
        self._timer.start()

    def values(self) -> tuple[dict, dict]:
        """({section: {key: value}}, {(section, key): message}) of the form."""
        out, bad = {}, {}
        for (section, key), f in self.fields.items():
            try:
                out.setdefault(section, {})[key] = f.value()
            except ValueError as exc:
                bad[(section, key)] = str(exc)
        return out, bad

    def validate(self) -> list[str]:
        """Check the form with the library's rules; show every message beside its field.
        Returns all problems (empty when the settings are valid)."""
        values, bad = self.values()
        raw = base.raw_config(self.obj)
        for section, keys in values.items():
            raw.setdefault(section, {}).update({k: v for k, v in keys.items() if (section, k) not in bad})
        messages = dict(bad)
        general = []
        try:
            cs_config.from_dict(raw, source=self.obj.Label, base_dir=base.base_dir(self.obj))
        except cs_config.ConfigError as exc:
            for p in exc.problems:
                m = _PROBLEM_KEY.match(p)
                if m and (m.group(1), m.group(2)) in self.fields:
                    messages.setdefault((m.group(1), m.group(2)), p[m.end():].lstrip(" :=").strip())
                else:
                    general.append(p)
        for k, f in self.fields.items():
            f.show_message(messages.get(k, ""))
        self.banner.setText("\n".join(general))
        self.banner.setVisible(bool(general))
        return [f"[{s}] {k}: {m}" for (s, k), m in messages.items()] + general

    def commit(self) -> int:
        """Write changed values to the object through doCommand (recorded in macros)."""
        values, _bad = self.values()
        n = 0
        ref = f"App.getDocument({self.obj.Document.Name!r}).getObject({self.obj.Name!r})"
        for section, keys in values.items():
            for key, value in keys.items():
                if base.get_key(self.obj, section, key) != value:
                    FreeCADGui.doCommand(f"{ref}.{base.prop_name(section, key)} = {value!r}")
                    n += 1
        return n


class TaskPanel:
    """Settings of one stage object + the worker that runs it (and whatever it needs)."""

    TITLE = "CitySeam"
    ICON = "CitySeam"

    def __init__(self, obj):
        self.obj = obj
        icon = freecad_workbench.icon(self.ICON)
        self.settings = SettingsForm(obj, f"{self.TITLE}: {obj.Label}", icon, self.hints(obj))
        self.add_extras(self.settings)
        self.worker_widget = worker.WorkerWidget()
        self.worker_widget.setWindowTitle("Run")
        self.runner = worker.JobRunner(self.worker_widget, self._done)
        self.form = [self.settings.widget, self.worker_widget]
        self._closing = False

    def hints(self, obj) -> dict:
        """{(section, key): [suggested values]} for editable combo boxes."""
        return {}

    def add_extras(self, settings):
        """Add noun-specific widgets to settings.extra."""

    def getStandardButtons(self):
        return buttons("Ok", "Cancel")

    def accept(self):
        if self.runner.running:
            return False
        problems = self.settings.validate()
        if problems:
            self.worker_widget.status.setText("Fix the settings marked in red first.")
            return False
        self.settings.commit()
        FreeCADGui.doCommand("# CitySeam: the stages run in a worker thread; headless: App.ActiveDocument.recompute()")
        self.runner.start(self.obj)
        return False  # closed by _done when the worker has finished

    def _done(self, ok):
        if ok:
            self.close()
            fit_view()

    def reject(self):
        if self.runner.running:
            self.runner.cancel()
            return False
        self._reset_edit()
        return True  # FreeCAD closes the dialog

    def _reset_edit(self):
        gdoc = FreeCADGui.getDocument(self.obj.Document.Name)
        if gdoc is not None and gdoc.getInEdit() is not None:
            gdoc.resetEdit()

    def close(self):
        """Close the panel from code (after a successful run)."""
        if self._closing:
            return
        self._closing = True
        self._reset_edit()
        if FreeCADGui.Control.activeDialog():
            FreeCADGui.Control.closeDialog()


class RunPanel:
    """Just the worker: used by Run all and Export when no settings need editing."""

    def __init__(self, target, title="CitySeam: run", force=False):
        self.target = target
        self.worker_widget = worker.WorkerWidget()
        self.worker_widget.setWindowTitle(title)
        self.runner = worker.JobRunner(self.worker_widget, self._done)
        self.form = self.worker_widget
        self.force = force
        QtCore.QTimer.singleShot(0, lambda: self.runner.start(self.target, force=self.force))

    def getStandardButtons(self):
        return buttons("Close")

    def _done(self, ok):
        if ok:
            fit_view()
            FreeCADGui.Control.closeDialog()

    def reject(self):
        if self.runner.running:
            self.runner.cancel()
            return False
        return True


def fit_view():
    gdoc = FreeCADGui.ActiveDocument
    if gdoc is not None and gdoc.ActiveView is not None and hasattr(gdoc.ActiveView, "fitAll"):
        gdoc.ActiveView.viewIsometric()
        gdoc.ActiveView.fitAll()
