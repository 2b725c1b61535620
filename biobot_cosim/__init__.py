"""biobot-cosim: FMI co-simulation of cardiomyocyte-driven biohybrid microrobots."""

__version__ = "0.1.0"  # the one source of the version (pyproject.toml reads it; `biobot-cosim --version`)
