"""Studies on the library: simulation and drive studies, figures, capability, workspace."""
