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


def _fill(item, value, depth=0):
    """Add a JSON value's children under a QTreeWidgetItem."""
    if isinstance(value, dict):
        for k, v in value.items():
            child = QtGui.QTreeWidgetItem(item, [str(k), "" if isinstance(v, (dict, list)) else _fmt(v)])
            _fill(child, v, depth + 1)
    elif isinstance(value, list):
        if len(value) > 200 or all(not isinstance(v, (dict, list)) for v in value):
            item.setText(1, ", ".join(_fmt(v) for v in value[:50]) + (" ..." if len(value) > 50 else ""))
            return
        for i, v in enumerate(value):
            child = QtGui.QTreeWidgetItem(item, [str(i), "" if isinstance(v, (dict, list)) else _fmt(v)])
            _fill(child, v, depth + 1)


def _fmt(v):
    if isinstance(v, float):
        return f"{v:,.6g}" if abs(v) < 1e6 else f"{v:,.1f}"
    return str(v)


def _report_tree(text):
    tree = QtGui.QTreeWidget()
    tree.setHeaderLabels(["Item", "Value"])
    tree.setColumnWidth(0, 260)
    try:
        data = json.loads(text) if text else {}
    except ValueError:
        data = {"report": text}
    if not data:
        data = {"report": "(none: recompute this object)"}
    _fill(tree.invisibleRootItem(), data)
    tree.expandToDepth(0)
    return tree


def build(target):
    """A QDialog with one tab per stage upstream of ``target``."""
    dlg = QtGui.QDialog(FreeCADGui.getMainWindow())
    dlg.setWindowTitle("CitySeam quality report")
    dlg.resize(760, 520)
    lay = QtGui.QVBoxLayout(dlg)
    tabs = QtGui.QTabWidget()
    lay.addWidget(tabs)
    for o in base.chain(target):
        if not o.Proxy.HAS_STAGE:
            continue
        page = QtGui.QWidget()
        pl = QtGui.QVBoxLayout(page)
        status = QtGui.QLabel(f"<b>{o.Label}</b>: {o.Status or 'not run yet'}")
        status.setWordWrap(True)
        pl.addWidget(status)
        pl.addWidget(_report_tree(o.Report), 2)
        if "FeatureReport" in o.PropertiesList:
            try:
                records = json.loads(o.FeatureReport or "[]")
            except ValueError:
                records = []
            if records:
                pl.addWidget(QtGui.QLabel(f"{len(records)} repaired or rejected features:"))
                pl.addWidget(_feature_table(records), 3)
            else:
                pl.addWidget(QtGui.QLabel("Every feature was used as it is: none repaired, none rejected."))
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
