"""Two-dimensional quality meshing of planar domains (:mod:`.tri2d`): constrained Delaunay
triangulation, refinement and smoothing, in numpy or through the compiled mesher (cityseam.native).
Used by the surface stage for the terrain and every building face, and by the union walk."""
