"""The Quality report dialog: every stage's report, and a table of the repaired/rejected features."""
import json

import FreeCADGui
from PySide import QtGui

from freecad_workbench.objects import base


def _feature_table(records):
    table = QtGui.QTableWidget(len(records), 3)
    table.setHorizontalHeaderLabels(["Feature", "Status", "What happened"])
    for i, r in enumerate(records):
        for j, text in enumerate((str(r.get("id")), str(r.get("status")), "; ".join(r.get("reasons", [])))):
            table.setItem(i, j, QtGui.QTableWidgetItem(text))
    table.horizontalHeader().setStretchLastSection(True)
    table.setEditTriggers(QtGui.QAbstractItemView.NoEditTriggers)
    table.setSortingEnabled(True)
    return table


def build(target):
    """A QDialog with one tab per stage upstream of ``target``."""
    dlg = QtGui.QDialog(FreeCADGui.getMainWindow())
    dlg.setWindowTitle("CitySeam quality report")
    dlg.resize(760, 520)
    lay = QtGui.QVBoxLayout(dlg)
    tabs = QtGui.QTabWidget()
    lay.addWidget(tabs)
    for o in base.chain(target):
        page = QtGui.QWidget()
        pl = QtGui.QVBoxLayout(page)
        status = QtGui.QLabel(f"<b>{o.Label}</b>: {o.Status or 'not run yet'}")
        status.setWordWrap(True)
        pl.addWidget(status)
        text = QtGui.QPlainTextEdit(o.Report or "(no report: recompute this object)")
        text.setReadOnly(True)
        pl.addWidget(text, 2)
        if "FeatureReport" in o.PropertiesList:
            try:
                records = json.loads(o.FeatureReport or "[]")
            except ValueError:
                records = []
            pl.addWidget(QtGui.QLabel(f"{len(records)} repaired or rejected features:"))
            pl.addWidget(_feature_table(records), 3)
        tabs.addTab(page, o.Label)
    buttons = QtGui.QDialogButtonBox(QtGui.QDialogButtonBox.Close)
    buttons.rejected.connect(dlg.reject)
    lay.addWidget(buttons)
    return dlg


def show(target):
    if target is None:
        return None
    dlg = build(target)
    dlg.show()
    return dlg
