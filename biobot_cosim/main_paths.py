"""Where the shipped scenario files are (so tests and commands need no hard-coded paths)."""

from pathlib import Path

SCENARIOS_DIR = Path(__file__).resolve().parent.parent / "scenarios"
PAPER_SCENARIOS = {name: SCENARIOS_DIR / "paper" / f"{name}.toml" for name in ("AS", "VS", "AG", "VG")}
