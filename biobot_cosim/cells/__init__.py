"""The cell layer: the contract a cell-model FMU meets to drive a joint (roles, units, checks),
phenotype presets, the independent NumPy Land 2017 reference, the import of CellML and Myokit
models as cell FMUs, cross-tool validation and the single-joint demo. Built on the FMI layer;
knows nothing of robots or scenarios."""
