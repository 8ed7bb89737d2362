"""The CitySeam_* commands. Every document change goes through FreeCADGui.doCommand calling the
factories in freecad_workbench.objects, so what a user clicks is recorded as a replayable macro.
Long stages then run in the worker (task panel with progress, log, elapsed time and Cancel).
"""
import FreeCAD
import FreeCADGui
from PySide import QtCore, QtGui

import freecad_workbench
from freecad_workbench import preferences


def _doc():
    return FreeCAD.ActiveDocument


def find(noun, doc=None):
    """The stage object of ``noun`` for the current selection's site, else the document's first."""
    doc = doc or _doc()
    if doc is None:
        return None
    from freecad_workbench.objects import base
    sel = [o for o in FreeCADGui.Selection.getSelection() if isinstance(getattr(o, "Proxy", None), base.StageProxy)]
    site = base.find_site(sel[0]) if sel else None
    if sel and sel[0].Proxy.NOUN == "site":
        site = sel[0]
    candidates = [o for o in doc.Objects if isinstance(getattr(o, "Proxy", None), base.StageProxy)
                  and o.Proxy.NOUN == noun]
    if site is not None:
        mine = [o for o in candidates if o is site or base.find_site(o) is site]
        if mine:
            return mine[0]
    return candidates[0] if candidates else None


def seed_for(*sections):
    """Defaults for new stage objects: the site's config file when it has one, else the preferences."""
    seed = preferences.seed_values()
    site = find("site")
    if site is not None and site.ConfigFile:
        from cityseam import config as cs_config
        try:
            seed = cs_config.load(site.ConfigFile).to_dict()
        except cs_config.ConfigError:
            pass  # the preferences then; the task panel shows the problems
    return {s: seed.get(s, {}) for s in sections}


def _ref(obj):
    return f"App.getDocument({obj.Document.Name!r}).getObject({obj.Name!r})"


def _run(cmd):
    FreeCADGui.doCommand(cmd)


def _open_panel(obj):
    """Open the object's task panel (its settings and the worker)."""
    if FreeCADGui.Control.activeDialog():
        FreeCADGui.Control.closeDialog()
    FreeCADGui.getDocument(obj.Document.Name).setEdit(obj.Name)


def _ensure_doc():
    if _doc() is None:
        _run("App.newDocument('CitySeam')")
    return _doc()


def _need(noun, what):
    obj = find(noun)
    if obj is None:
        QtGui.QMessageBox.information(FreeCADGui.getMainWindow(), "CitySeam",
                                      f"Create the {what} first.")
    return obj


class _Command:
    NAME = ""
    ICON = "CitySeam"
    MENU = ""
    TIP = ""
    NEEDS = None  # noun that must exist for the command to be active

    def GetResources(self):
        return {"Pixmap": freecad_workbench.icon(self.ICON), "MenuText": self.MENU, "ToolTip": self.TIP}

    def IsActive(self):
        if self.NEEDS is None:
            return True
        return _doc() is not None and find(self.NEEDS) is not None


class NewSite(_Command):
    NAME, ICON = "CitySeam_NewSite", "CitySeam_NewSite"
    MENU = "New site from config..."
    TIP = "Create a CitySeam site (one object per stage) from a TOML config file"

    def Activated(self):
        path, _ = QtGui.QFileDialog.getOpenFileName(FreeCADGui.getMainWindow(), "CitySeam config",
                                                    "", "CitySeam config (*.toml)")
        if path:
            new_site_from_config(path)


def new_site_from_config(path):
    """Create the site and its footprints and buildings, then run them in the worker (returns its panel)."""
    from cityseam import config as cs_config
    try:
        cs_config.load(path)
    except cs_config.ConfigError as exc:
        from freecad_workbench import worker
        worker.show_error(f"{path}: the configuration has {len(exc.problems)} problem(s)", "\n".join(exc.problems))
        return None
    doc = _ensure_doc()
    _run("from freecad_workbench.objects import site as cs_site")
    _run(f"cs_objs = cs_site.load_site(App.getDocument({doc.Name!r}), {path!r}, "
         "stages=('footprints', 'buildings'))")
    buildings = find("buildings", doc)
    return run_in_worker(buildings, "CitySeam: new site")


def run_in_worker(target, title, force=False):
    from freecad_workbench.taskpanels.base import RunPanel
    if FreeCADGui.Control.activeDialog():
        FreeCADGui.Control.closeDialog()
    panel = RunPanel(target, title, force=force)
    FreeCADGui.Control.showDialog(panel)
    return panel


class ImportFootprints(_Command):
    NAME, ICON = "CitySeam_ImportFootprints", "CitySeam_ImportFootprints"
    MENU = "Import footprints..."
    TIP = "Read a footprint file (shapefile, GeoPackage, GeoJSON, OSM PBF, any OGR source) into a new site"

    def Activated(self):
        path, _ = QtGui.QFileDialog.getOpenFileName(
            FreeCADGui.getMainWindow(), "Footprints", "",
            "Footprints (*.shp *.gpkg *.geojson *.json *.pbf *.osm *.kml *.gml);;All files (*)")
        if path:
            import_footprints(path)


def import_footprints(path):
    """A new site with footprints from ``path`` (height field guessed); opens its task panel."""
    doc = _ensure_doc()
    _run("from freecad_workbench import importer as cs_importer")
    _run(f"cs_fp = cs_importer.make_site_from_footprints(App.getDocument({doc.Name!r}), {path!r})")
    fp = [o for o in doc.Objects if getattr(o, "Proxy", None) is not None
          and getattr(o.Proxy, "NOUN", "") == "footprints"][-1]
    _open_panel(fp)
    return fp


class ImportTerrain(_Command):
    NAME, ICON = "CitySeam_ImportTerrain", "CitySeam_ImportTerrain"
    MENU = "Import terrain (DEM)..."
    TIP = "Use a DEM raster (GeoTIFF, ESRI grid, any GDAL raster) as the terrain of the seamless surface"
    NEEDS = "buildings"

    def Activated(self):
        path, _ = QtGui.QFileDialog.getOpenFileName(
            FreeCADGui.getMainWindow(), "Terrain (DEM)", "",
            "Rasters (*.tif *.tiff *.asc *.adf *.dem *.img *.vrt);;All files (*)")
        if not path:
            return
        surf = find("surface")
        if surf is None:
            b = find("buildings")
            dom = find("domain")
            _run("from freecad_workbench.objects import surface as cs_surface")
            _run(f"cs_surf = cs_surface.make_surface(App.ActiveDocument, {_ref(b)}, "
                 f"{_ref(dom) if dom else None}, dem={path!r})")
            surf = find("surface")
        else:
            _run(f"{_ref(surf)}.Dem = {path!r}")
        _open_panel(surf)


class Buildings(_Command):
    NAME, ICON = "CitySeam_Buildings", "CitySeam_Buildings"
    MENU = "Buildings (extrude and union)"
    TIP = "Extrude the footprints and unite touching buildings (engine: walk, occ or crosscheck)"
    NEEDS = "footprints"

    def Activated(self):
        b = find("buildings")
        if b is None:
            fp = find("footprints")
            _run("from freecad_workbench.objects import buildings as cs_buildings")
            _run(f"cs_b = cs_buildings.make_buildings(App.ActiveDocument, {_ref(fp)}, "
                 f"seed={seed_for('buildings')!r})")
            b = find("buildings")
        _open_panel(b)


class Surface(_Command):
    NAME, ICON = "CitySeam_Surface", "CitySeam_Surface"
    MENU = "Seamless surface"
    TIP = "Stitch the buildings into the terrain: one seamless triangulated surface"
    NEEDS = "buildings"

    def Activated(self):
        s = find("surface")
        if s is None:
            b, dom = find("buildings"), find("domain")
            _run("from freecad_workbench.objects import surface as cs_surface")
            _run(f"cs_surf = cs_surface.make_surface(App.ActiveDocument, {_ref(b)}, "
                 f"{_ref(dom) if dom else None}, seed={seed_for('terrain')!r})")
            s = find("surface")
        _open_panel(s)


class Domain(_Command):
    NAME, ICON = "CitySeam_Domain", "CitySeam_Domain"
    MENU = "CFD domain"
    TIP = ("Size the CFD domain for the wind direction (COST 732 / AIJ) and close the surface with inlet, outlet, "
           "sides and top")
    NEEDS = "buildings"

    def Activated(self):
        dom = find("domain")
        if dom is None:
            dom = make_domain_chain()
        _open_panel(dom)


def make_domain_chain():
    """Domain (and surface + closed domain) objects for the current site, via doCommand."""
    b = find("buildings")
    _run("from freecad_workbench.objects import domain as cs_domain, surface as cs_surface, "
         "closure as cs_closure")
    dom = find("domain")
    if dom is None:
        _run(f"cs_dom = cs_domain.make_domain(App.ActiveDocument, {_ref(b)}, seed={seed_for('domain')!r})")
        dom = find("domain")
    surf = find("surface")
    if surf is None:
        _run(f"cs_surf = cs_surface.make_surface(App.ActiveDocument, {_ref(b)}, {_ref(dom)}, "
             f"seed={seed_for('terrain')!r})")
        surf = find("surface")
    elif surf.Domain is None:
        _run(f"{_ref(surf)}.Domain = {_ref(dom)}")
    if find("closure") is None:
        _run(f"cs_closed = cs_closure.make_closure(App.ActiveDocument, {_ref(surf)}, {_ref(dom)})")
    return dom


class VolumeMesh(_Command):
    NAME, ICON = "CitySeam_VolumeMesh", "CitySeam_VolumeMesh"
    MENU = "Volume mesh"
    TIP = "Fill the closed domain with tetrahedra (Gmsh HXT or Netgen, in a separate process)"
    NEEDS = "buildings"

    def Activated(self):
        vm = find("volume_mesh")
        if vm is None:
            if find("closure") is None:
                make_domain_chain()
            _run("from freecad_workbench.objects import volume_mesh as cs_vm")
            _run(f"cs_vm_obj = cs_vm.make_volume_mesh(App.ActiveDocument, {_ref(find('closure'))}, "
                 f"seed={seed_for('mesh')!r})")
            vm = find("volume_mesh")
        _open_panel(vm)


FEM_WARN_TETS = 100_000  # above it, ask first: making a FemMesh blocks the GUI for seconds per 100k tets


class MakeFemMesh(_Command):
    NAME, ICON = "CitySeam_MakeFemMesh", "CitySeam_VolumeMesh"
    MENU = "Make FEM mesh"
    TIP = ("Copy the volume mesh into a FreeCAD Fem mesh (tetrahedra and one face group per patch) "
           "for the Fem workbench's tools; the exports do not need it")
    NEEDS = "volume_mesh"

    def IsActive(self):
        vm = find("volume_mesh") if _doc() is not None else None
        return vm is not None and getattr(vm, "Tetrahedra", 0) > 0

    def Activated(self):
        vm = find("volume_mesh")
        n = int(getattr(vm, "Tetrahedra", 0))
        if n > FEM_WARN_TETS:
            answer = QtGui.QMessageBox.question(
                FreeCADGui.getMainWindow(), "CitySeam",
                f"The volume mesh has {n:,} tetrahedra. Copying them into a FreeCAD Fem mesh keeps "
                f"FreeCAD busy for about {max(1, round(n / 40_000))} s.\n\nThe OpenFOAM, Fluent, Gmsh and VTU "
                "exports do not need it. Make the Fem mesh?",
                QtGui.QMessageBox.Yes | QtGui.QMessageBox.No, QtGui.QMessageBox.No)
            if answer != QtGui.QMessageBox.Yes:
                return
        _run("from freecad_workbench.objects import volume_mesh as cs_vm")
        QtGui.QApplication.setOverrideCursor(QtGui.QCursor(QtCore.Qt.WaitCursor))
        try:
            _run(f"cs_fem = cs_vm.make_fem_mesh(App.ActiveDocument, {_ref(vm)})")
        finally:
            QtGui.QApplication.restoreOverrideCursor()


class QualityReport(_Command):
    NAME, ICON = "CitySeam_QualityReport", "CitySeam_QualityReport"
    MENU = "Quality report"
    TIP = "Show what every stage did: feature accounting, union, surface and mesh quality"

    def IsActive(self):
        return _doc() is not None and find("site") is not None

    def Activated(self):
        from freecad_workbench import report_dialog
        target = find("export") or find("volume_mesh") or find("closure") or find("surface") \
            or find("buildings") or find("footprints")
        report_dialog.show(target or find("site"))


class Export(_Command):
    NAME, ICON = "CitySeam_Export", "CitySeam_Export"
    MENU = "Export..."
    TIP = "Write the results: STEP / STL / OBJ buildings, OpenFOAM case, Gmsh, VTU, Fluent meshes"
    NEEDS = "footprints"

    def Activated(self):
        ex = find("export")
        if ex is None:
            last = find("volume_mesh") or find("closure") or find("surface") or find("buildings") or find("footprints")
            _run("from freecad_workbench.objects import export as cs_export")
            _run(f"cs_ex = cs_export.make_export(App.ActiveDocument, {_ref(last)}, seed={seed_for('case')!r})")
            ex = find("export")
        _open_panel(ex)


class RunAll(_Command):
    NAME, ICON = "CitySeam_RunAll", "CitySeam_RunAll"
    MENU = "Run all"
    TIP = "Create any missing stage and run the whole site up to the export, in the background"
    NEEDS = "footprints"

    def Activated(self):
        run_all()


def run_all():
    """Complete the site's chain (buildings ... volume mesh, export) and run it in the worker."""
    site = find("site")
    if find("buildings") is None:
        _run("from freecad_workbench.objects import buildings as cs_buildings")
        _run(f"cs_b = cs_buildings.make_buildings(App.ActiveDocument, {_ref(find('footprints'))}, "
             f"seed={seed_for('buildings')!r})")
    dom = find("domain")
    if dom is None or dom.Enabled:
        if find("closure") is None:
            make_domain_chain()
        if find("volume_mesh") is None:
            _run("from freecad_workbench.objects import volume_mesh as cs_vm")
            _run(f"cs_vm_obj = cs_vm.make_volume_mesh(App.ActiveDocument, {_ref(find('closure'))}, "
                 f"seed={seed_for('mesh')!r})")
    ex = find("export")
    last = find("volume_mesh") or find("closure") or find("surface") or find("buildings")
    if ex is None:
        _run("from freecad_workbench.objects import export as cs_export")
        _run(f"cs_ex = cs_export.make_export(App.ActiveDocument, {_ref(last)}, seed={seed_for('case')!r})")
        ex = find("export")
    elif ex.Source is not last:
        _run(f"{_ref(ex)}.Source = {_ref(last)}")
    _run("# CitySeam: Run all runs the stages in a worker thread; headless: App.ActiveDocument.recompute()")
    return run_in_worker(ex, f"CitySeam: run all ({site.Label if site else ''})")


# the wind study and validation commands live beside their panels
from freecad_workbench.taskpanels import study as _study  # noqa: E402
from freecad_workbench.taskpanels import validate as _validate  # noqa: E402

COMMANDS = [NewSite, ImportFootprints, ImportTerrain, Buildings, Surface, Domain, VolumeMesh,
            QualityReport, Export, RunAll, MakeFemMesh, _study.StudyCommand, _study.SolveCommand,
            _validate.ValidateCommand]
TOOLBAR = [c.NAME for c in COMMANDS if c is not MakeFemMesh]
MENU = [c.NAME for c in COMMANDS]
CONTEXT = ["CitySeam_QualityReport", "CitySeam_Export", "CitySeam_RunAll"]


def register():
    for cls in COMMANDS:
        FreeCADGui.addCommand(cls.NAME, cls())
