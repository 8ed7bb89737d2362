"""Validation against measurements: ``cityseam validate aij --case A``.

CitySeam's meshes and OpenFOAM cases scored against the wind-tunnel benchmarks of the Architectural
Institute of Japan (the cleaned AIJ Urban Wind Environment release, CC BY 4.0; data in samples/aij/).

Modules, in the order a validation runs them:

* :mod:`.reader`: a case folder of the cleaned format (geometry boxes, measured points, approach flow,
  flow direction per wind direction);
* :mod:`.site`: the case as a CitySeam site (footprints, configuration, inlet from the approach flow);
* :mod:`.sample`: the solved case's fields at the measured points (points in a building excluded);
* :mod:`.scores`: hit rate q (VDI 3783-9), FAC2, R, NMSE, FB;
* :mod:`.plots`: the scatter plot and the map of the errors;
* :mod:`.run`: the whole chain, validation.json, points.csv and the Markdown table.
"""
