"""The volume mesh: tetrahedra of the closed domain with named boundary patches (:mod:`.mesh`:
``mesh_volume``, ``VolumeMesh``), made by Gmsh HXT (:mod:`.gmsh_job`) or Netgen (:mod:`.netgen_job`)
in a child process. This file imports nothing, so that a child job loads only what it runs."""
