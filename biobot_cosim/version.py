"""The package's version: its one source (pyproject.toml reads it; ``biobot-cosim --version``, every
result's metadata and the Python FMUs show it). A foundation module: it imports nothing."""

__version__ = "0.1.0"
