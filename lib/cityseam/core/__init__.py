"""What every stage shares: the data model (model), tolerances, array geometry, the run report,
atomic file writing (io_util), child processes (child), the OpenCASCADE entry (occ), heap
statistics and the registry of engines and formats. Nothing here imports a later stage."""
