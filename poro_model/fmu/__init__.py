"""The co-simulation FMU: its variable table, its kernel file, the builder and the run time
(``poro_model.fmu.runtime``: the sources copied into every FMU, never the solver)."""
