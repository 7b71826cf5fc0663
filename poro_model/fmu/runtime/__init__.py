"""The FMU's run time (``fmu_src/`` at the top of the source tree): sources that are copied into
every FMU, never imported by the solver. ``kernels.py`` and ``slave_template.py`` make the
Python (pythonfmu) runtime and import numpy only."""
