"""The studies layer: design studies (sweeps, Latin hypercubes, Sobol sensitivity, calibration)
over scenario keys, run on a Dask cluster, with results that survive a crash and resume. Built on
the co-simulation and results layers; the CLI sits above."""
