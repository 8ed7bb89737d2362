"""CitySeam document objects: one module per noun, each with a proxy and a make_<noun>() factory.

Factories are what commands and macros call (``FreeCADGui.doCommand`` records them), e.g.::

    from freecad_workbench.objects import site, footprints
    s = site.make_site(doc, config_path="samples/okc/okc.toml")
"""
