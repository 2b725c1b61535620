"""The paper's target values, read from ``paper_targets.toml`` (the one copy of them): the
four-way comparison table, the per-joint tables of the straight runs and the headline ratios."""

from __future__ import annotations

import functools
import tomllib
from dataclasses import dataclass
from pathlib import Path

TARGETS_FILE = Path(__file__).with_name("paper_targets.toml")


@dataclass(frozen=True)
class Ratio:
    name: str
    metric: str
    numerator: str
    denominator: str
    value: float


@dataclass(frozen=True)
class Targets:
    metrics: dict[str, dict[str, float]]  # metric -> condition -> value
    phase_lags_s: dict[str, list[float]]  # condition -> J1-J2, J2-J3, J3-J4
    joints: dict[str, dict[str, list[float]]]  # condition -> per-joint metric -> J1..J4
    ratios: tuple[Ratio, ...]

    def value(self, metric: str, condition: str) -> float | None:
        return self.metrics.get(metric, {}).get(condition)


@functools.lru_cache(maxsize=4)
def load_targets(path: Path = TARGETS_FILE) -> Targets:
    """The targets in ``path`` (default: the paper's)."""
    data = tomllib.loads(Path(path).read_text())
    return Targets(
        data["metrics"],
        data.get("phase_lags_s", {}),
        data.get("joints", {}),
        tuple(Ratio(**r) for r in data.get("ratios", [])),
    )
