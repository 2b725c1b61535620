"""The co-simulation layer: the scenario schema and files, the coupling of cell FMUs and joints,
the master algorithms, the steering controller, events, the recorder and the orchestrator that
steps them. Built on the FMI, cell, mechanics and results layers."""
