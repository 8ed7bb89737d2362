"""Writing the outputs: the united buildings (:mod:`.buildings`), the seamless surface
(:mod:`.surface`), its quality report (:mod:`.quality_report`), the volume mesh in every format
(:mod:`.mesh`, one module per format) and the ready-to-run OpenFOAM case (:mod:`.openfoam_case`).
This file imports nothing, so that a child job (the STEP writer) loads only what it runs."""
