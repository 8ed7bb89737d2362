"""CitySeam preferences (Edit > Preferences > CitySeam): defaults for new sites.

Stored under User parameter:BaseApp/Preferences/Mod/CitySeam. Only the workbench reads
them; they become plain property values of new document objects (the library never sees them).
"""
import FreeCAD

PARAM_PATH = "User parameter:BaseApp/Preferences/Mod/CitySeam"

# name: (kind, default, label, tooltip, (min, max, step, decimals) for numbers)
PREFERENCES = {
    "Precision": ("float", 0.001, "Default precision (m)", "snap grid of new sites ([project] precision)", (1e-6, 1.0, 0.001, 6)),
    "NearEdge": ("float", 2.0, "Terrain edge near buildings (m)", "[terrain] near_edge of new sites", (0.01, 1000.0, 0.5, 3)),
    "BuildingSize": ("float", 2.0, "Cell size on buildings (m)", "[mesh] building_size of new sites", (0.01, 1000.0, 0.5, 3)),
    "TerrainSize": ("float", 5.0, "Cell size on the terrain (m)", "[mesh] terrain_size of new sites", (0.01, 1000.0, 0.5, 3)),
    "MaxSize": ("float", 60.0, "Largest cell size (m)", "[mesh] max_size of new sites", (0.1, 10000.0, 5.0, 3)),
    "NetgenThreads": ("int", 1, "Mesher threads", "[mesh] threads of new sites (Gmsh or Netgen; 1 was fastest on 2 cores)", (1, 256, 1, 0)),
    "OutputDir": ("path", "", "Output folder", "where exports go; empty: an 'out' folder beside the config or the document", None),
    "Engine": ("choice", "walk", "Union engine", "[buildings] engine of new sites", ("walk", "occ", "crosscheck")),
}

# preference -> (config section, key) it seeds in new documents
SEEDS = {
    "Precision": ("project", "precision"),
    "NearEdge": ("terrain", "near_edge"),
    "BuildingSize": ("mesh", "building_size"),
    "TerrainSize": ("mesh", "terrain_size"),
    "MaxSize": ("mesh", "max_size"),
    "NetgenThreads": ("mesh", "threads"),
    "Engine": ("buildings", "engine"),
}


def params():
    return FreeCAD.ParamGet(PARAM_PATH)


def get(name):
    """The current value of one preference (its default when never set)."""
    kind, default = PREFERENCES[name][0], PREFERENCES[name][1]
    p = params()
    if kind == "float":
        return p.GetFloat(name, default)
    if kind == "int":
        return p.GetInt(name, default)
    return p.GetString(name, default) or default


def set(name, value):  # noqa: A001  (mirrors ParamGet naming)
    kind = PREFERENCES[name][0]
    p = params()
    if kind == "float":
        p.SetFloat(name, float(value))
    elif kind == "int":
        p.SetInt(name, int(value))
    else:
        p.SetString(name, str(value))


def seed_values() -> dict:
    """{section: {key: value}} defaults for a new site, from the preferences."""
    out = {}
    for name, (section, key) in SEEDS.items():
        out.setdefault(section, {})[key] = get(name)
    return out


class PreferencePage:
    """The preference page (a plain Qt form; FreeCAD calls loadSettings/saveSettings)."""

    def __init__(self, parent=None):
        from PySide import QtGui
        self.form = QtGui.QWidget(parent)
        self.form.setWindowTitle("CitySeam")
        layout = QtGui.QFormLayout(self.form)
        self.widgets = {}
        for name, (kind, _default, label, tip, rng) in PREFERENCES.items():
            if kind == "float":
                w = QtGui.QDoubleSpinBox()
                w.setRange(rng[0], rng[1])
                w.setSingleStep(rng[2])
                w.setDecimals(rng[3])
            elif kind == "int":
                w = QtGui.QSpinBox()
                w.setRange(rng[0], rng[1])
            elif kind == "choice":
                w = QtGui.QComboBox()
                w.addItems(list(rng))
            else:
                w = QtGui.QLineEdit()
                w.setPlaceholderText("beside the config file")
            w.setToolTip(tip)
            w.setObjectName(name)
            layout.addRow(label, w)
            self.widgets[name] = w
        note = QtGui.QLabel("These values seed new CitySeam sites; existing documents keep their own properties.")
        note.setWordWrap(True)
        layout.addRow(note)

    def loadSettings(self):
        for name, w in self.widgets.items():
            value = get(name)
            kind = PREFERENCES[name][0]
            if kind in ("float", "int"):
                w.setValue(value)
            elif kind == "choice":
                w.setCurrentIndex(max(0, w.findText(value)))
            else:
                w.setText(value)

    def saveSettings(self):
        for name, w in self.widgets.items():
            kind = PREFERENCES[name][0]
            if kind in ("float", "int"):
                set(name, w.value())
            elif kind == "choice":
                set(name, w.currentText())
            else:
                set(name, w.text().strip())


def register():
    import FreeCADGui
    FreeCADGui.addPreferencePage(PreferencePage, "CitySeam")
