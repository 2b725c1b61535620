"""The public Python API (re-exported from the package's top level): run, load, Result,
load_scenario, study. The command line is its thinnest client."""
