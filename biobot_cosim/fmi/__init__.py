"""The FMI layer: building FMUs from ``fmus/``, their model descriptions, running one instance
(co-simulation or model exchange) and the native batch exchange. Knows nothing of cells, robots
or scenarios."""
