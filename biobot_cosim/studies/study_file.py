"""Study files: TOML naming the base scenarios, the duration, the metrics to keep and the design
over scenario keys (``docs/studies.md`` documents every key).

Owns the schema (pydantic), reading with every problem listed (file and key), and the expansion of
a design variable into scenario overrides: a variable sets one key, or several keys each to a
factor times its value (e.g. the friction anisotropy sets mu_s,bwd and mu_k,bwd). It does not run
anything.
"""

from __future__ import annotations

import hashlib
import json
import re
import tomllib
from pathlib import Path
from typing import Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from ..cosim.overrides import overlaps, override_with_paths_from
from ..cosim.scenario_validation import describe_problem
from ..cosim.schema import check_name
from ..errors import ScenarioError
from ..paths import PAPER_SCENARIOS, SCENARIOS_DIR
from ..toml_text import toml_literal

CONFIG = ConfigDict(strict=True, allow_inf_nan=False, extra="forbid")
DESIGNS = ("grid", "list", "lhs", "sobol", "calibrate", "population")
POPULATION_VARIABLE = "robot_seed"  # a population design's own variable: each robot's variability.seed
Value = float | int | bool | str


_VALUE_KINDS = {"float": float, "int": int, "bool": bool, "str": str}  # the members of Value, as pydantic tags them


def _one_per_union(errors: list[dict]) -> list[dict]:
    """Pydantic's errors with those of a ``Value`` union cut to one per value: the member of the value's
    own type (nan: "not finite", not also "not a whole number, true or false, a string")."""
    out, seen = [], {}
    for err in errors:
        loc = tuple(err.get("loc", ()))
        if loc and loc[-1] in _VALUE_KINDS:
            key = loc[:-1]
            mine = type(err.get("input")) is _VALUE_KINDS[loc[-1]]
            err = {**err, "loc": key}  # the value's own key, without pydantic's member tag
            if key in seen:
                if mine:
                    out[seen[key]] = err
                continue
            seen[key] = len(out)
        out.append(err)
    return out


class Variable(BaseModel):
    """One design variable: the scenario key(s) it sets and the values it takes."""

    model_config = CONFIG

    name: str = Field(description="the variable's name (a column of the results table)")
    key: str | None = Field(None, description="the scenario key it sets, e.g. cell.parameters.T_ref")
    keys: dict[str, float] | None = Field(
        None, description="several keys, each set to factor * value, e.g. {'friction.mu_k_bwd' = 0.10}"
    )
    values: list[Value] | None = Field(None, description="grid: the values it takes")
    range: tuple[float, float] | None = Field(None, description="lhs, sobol, calibrate: [low, high]")
    log: bool = Field(False, description="sample the range uniformly in log (lhs, sobol, calibrate)")

    @model_validator(mode="before")
    @classmethod
    def _tuple_range(cls, data):
        if isinstance(data, dict) and isinstance(data.get("range"), list):
            data = {**data, "range": tuple(data["range"])}
        return data

    def key_paths(self) -> list[str]:
        """The scenario keys this variable sets."""
        return [self.key.strip()] if self.key is not None else [k.strip() for k in self.keys]

    @model_validator(mode="after")
    def _one_target(self):
        if not self.name.strip() or len(self.name) > 64 or re.search(r"[/\\\x00-\x1f]", self.name):
            raise ValueError(
                f"name {self.name[:40]!r}: a variable's name is a column and a figure's file name: 1 to 64 "
                "characters, no slash or control character"
            )
        if (self.key is None) == (self.keys is None):
            raise ValueError(f"{self.name}: give either key or keys")
        identity = [k for k in self.key_paths() if k.strip() in ("name", "extends")]
        if identity:
            raise ValueError(
                f"{self.name}: key {identity[0]!r}: a run's name is its identity (its base scenario's, a column "
                "of the table); vary a setting, not the name"
            )
        if self.keys is not None and not self.keys:
            raise ValueError(f"{self.name}.keys: empty: name at least one key and its factor")
        if self.range is not None:
            low, high = self.range
            if not low < high:
                raise ValueError(f"{self.name}.range: {list(self.range)} must be [low, high] with low < high")
            if self.log and low <= 0:
                raise ValueError(f"{self.name}.range: a log range needs low > 0")
        return self

    def overrides(self, value) -> list[str]:
        """The ``section.key=value`` overrides that set this variable to ``value``."""
        if self.key is not None:
            return [f"{self.key}={toml_literal(value)}"]
        return [f"{k}={toml_literal(factor * float(value))}" for k, factor in self.keys.items()]


class Target(BaseModel):
    """One term of a calibration's objective: a metric of one base scenario (or a ratio) and its weight."""

    model_config = CONFIG

    metric: str = Field(description="a metric key (speed_um_s, L_J3.peak_torque_uNm, ...) or ratio:<name>")
    scenario: str | None = Field(None, description="the base scenario (its name); None for a ratio")
    weight: float = Field(1.0, ge=0)
    value: float | None = Field(None, description="the target; default: the paper's (results/paper_targets.toml)")


class Design(BaseModel):
    model_config = CONFIG

    kind: Literal[DESIGNS] = Field(  # type: ignore[valid-type]
        description="grid, list, lhs, sobol, calibrate or population"
    )
    variables: list[Variable] = Field(
        default_factory=list, description="at least one, but for a population (its robots are its variable)"
    )
    n: int = Field(16, ge=1, le=100000, description="population: the robots (default 16), their seeds drawn from seed")
    points: list[dict[str, Value]] = Field(default_factory=list, description="list: one table per point")
    samples: int = Field(16, ge=1, le=100000, description="lhs: number of points")
    seed: int = Field(1, ge=0, description="lhs, sobol, calibrate, population: the random seed")
    base_samples: int = Field(
        32, ge=2, le=100000, description="sobol: N (SALib); the points are N (D + 2) (first-order and total indices)"
    )
    targets: list[Target] = Field(default_factory=list, description="calibrate: the objective's terms")
    population: int = Field(8, ge=4, le=1000, description="calibrate: candidates per generation")
    generations: int = Field(10, ge=1, le=10000, description="calibrate: the most generations")
    tolerance: float = Field(1e-3, gt=0, description="calibrate: stop when the population's spread falls below")

    @model_validator(mode="after")
    def _fits_the_kind(self):
        problems = []
        if not self.variables and self.kind != "population":
            problems.append("variables: a design needs at least one [[design.variables]]")
        names = [v.name for v in self.variables]
        if len(set(names)) != len(names):
            problems.append(f"variables: names repeat ({', '.join(names)})")
        for v in self.variables:
            if self.kind in ("grid", "population") and not v.values:
                problems.append(f"variables.{v.name}: a {self.kind} design needs values (a grid of them)")
            if self.kind == "population" and (v.name == POPULATION_VARIABLE or "variability.seed" in v.key_paths()):
                problems.append(
                    f"variables.{v.name}: a population sets variability.seed itself ({POPULATION_VARIABLE})"
                )
            if self.kind in ("lhs", "sobol", "calibrate") and v.range is None:
                problems.append(f"variables.{v.name}: a {self.kind} design needs a range")
        given = self.model_fields_set
        for key, kinds in (
            ("points", ("list",)),
            ("samples", ("lhs",)),
            ("base_samples", ("sobol",)),
            ("n", ("population",)),
        ):
            if key in given and self.kind not in kinds:
                problems.append(f"{key}: a {self.kind} design has no {key} (it is for {' and '.join(kinds)})")
        for key in ("targets", "population", "generations", "tolerance"):
            if key in given and self.kind != "calibrate":
                problems.append(f"{key}: a {self.kind} design has no {key} (it is for calibrate)")
        if "seed" in given and self.kind in ("grid", "list"):
            problems.append(f"seed: a {self.kind} design has no seed (it is for lhs, sobol, calibrate and population)")
        for v in self.variables:
            if self.kind in ("grid", "list", "population") and ({"range", "log"} & v.model_fields_set):
                problems.append(f"variables.{v.name}: a {self.kind} design takes values, not range or log")
            if self.kind not in ("grid", "population") and v.values is not None:
                problems.append(
                    f"variables.{v.name}: values are for a grid; a {self.kind} design takes a range"
                    if self.kind != "list"
                    else f"variables.{v.name}: a list design takes its values from points"
                )
        if self.kind == "list":
            if not self.points:
                problems.append("points: a list design needs [[design.points]]")
            for i, p in enumerate(self.points):
                if set(p) != set(names):
                    problems.append(f"points[{i}]: names {sorted(p)} are not the variables {sorted(names)}")
        if self.kind == "calibrate" and not self.targets:
            problems.append("targets: a calibration needs [[design.targets]]")
        setters: dict[str, str] = {}
        for i, v in enumerate(self.variables):
            for key in v.key_paths():
                other = next((k for k in setters if overlaps(k, key)), None)
                if other is not None:
                    problems.append(
                        f"variables[{i}] ({v.name}): sets {key}, which variable {setters[other]} sets too "
                        f"({other}): one key, one variable"
                    )
                setters[key] = v.name
        if problems:
            raise ValueError("; ".join(problems))
        if self.kind == "population" and POPULATION_VARIABLE not in names:
            self.variables.append(population_variable(self.n, self.seed))
        return self


def population_variable(n: int, seed: int) -> Variable:
    """The robots of a population design: n distinct seeds for variability.seed, drawn from the design's seed."""
    rng = np.random.default_rng(seed)
    seeds: dict[int, None] = {}  # in the order drawn, each once
    while len(seeds) < n:
        for s in rng.integers(0, 2**31 - 1, size=n).tolist():
            if len(seeds) < n:
                seeds.setdefault(int(s))
    return Variable(name=POPULATION_VARIABLE, key="variability.seed", values=list(seeds))


class StudySettings(BaseModel):
    model_config = CONFIG

    name: str = Field(description="the study's name (its default output folder)")
    description: str = ""
    scenarios: list[str] = Field(min_length=1, description="base scenarios: paper:VS or paths (from this file)")
    duration_s: float | None = Field(None, gt=0, description="simulated time of every run (default: the scenario's)")
    set: list[str] = Field(default_factory=list, description="overrides applied to every run, section.key=value")
    metrics: list[str] = Field(default_factory=lambda: ["*"], description="glob patterns of the metrics kept")
    timeseries: list[str] = Field(default_factory=list, description="signals kept per point (none by default)")
    plots: list[str] = Field(default_factory=lambda: ["speed_um_s"], description="metrics the report draws")
    design: Design

    @model_validator(mode="before")
    @classmethod
    def _set_is_a_list_of_strings(cls, data):
        given = data.get("set") if isinstance(data, dict) else None
        if isinstance(given, dict):  # set = {...} or [set]: the overrides are strings in a list
            key, value = next(iter(given.items()), ("section.key", "value"))
            try:
                example = f"{key}={toml_literal(value)}"
            except TypeError:
                example = f"{key}=..."
            raise ValueError(f"set: a list of 'section.key=value' strings, not a table: e.g. set = [{example!r}]")
        return data


def scenario_path(reference: str, study_dir: Path) -> Path:
    """``paper:VS`` is the packaged paper condition; ``packaged:<path>`` a packaged scenario; anything else
    a path from the study file's folder."""
    if reference.startswith("paper:"):
        name = reference.split(":", 1)[1]
        if name not in PAPER_SCENARIOS:
            raise ScenarioError(f"{reference!r}: the paper conditions are {', '.join(PAPER_SCENARIOS)}")
        return PAPER_SCENARIOS[name]
    if reference.startswith("packaged:"):
        path = (SCENARIOS_DIR / reference.split(":", 1)[1]).resolve()
        if SCENARIOS_DIR.resolve() not in path.parents:  # '../../etc/passwd' is no packaged scenario
            raise ScenarioError(f"{reference!r}: names a file outside the packaged scenarios ({SCENARIOS_DIR})")
        return path
    path = Path(reference)
    return path if path.is_absolute() else (study_dir / path).resolve()


def kept_copy_record(path: Path) -> dict | None:
    """The record (``study.json``) of the study folder whose kept ``study.toml`` ``path`` is, or None:
    a study rerun from its folder resolves its paths, and takes its ``--set``, as when it ran."""
    path = Path(path)
    if path.name != "study.toml":
        return None
    try:
        record = json.loads((path.parent / "study.json").read_text())
    except (OSError, ValueError):
        return None
    return record if isinstance(record, dict) and isinstance(record.get("base_dir"), str) else None


class Study:
    """A read and validated study file."""

    def __init__(
        self,
        path: Path,
        settings: StudySettings,
        text: str,
        overrides: list[str] | None = None,
        base_dir: Path | None = None,
    ):
        self.path = path
        self.settings = settings
        self.text = text
        self.overrides = list(overrides or [])  # from the command line, already in settings.set
        self.base_dir = Path(base_dir) if base_dir is not None else path.parent  # relative scenario paths
        self.kept_in: Path | None = None  # the study folder whose kept study.toml this is (rerun there)
        self.source = path  # the study file it came from (a kept copy's: the original)

    @property
    def name(self) -> str:
        return self.settings.name

    @property
    def design(self) -> Design:
        return self.settings.design

    @property
    def hash(self) -> str:
        return hashlib.sha256(self.text.encode()).hexdigest()[:16]

    def base_paths(self) -> list[Path]:
        return [scenario_path(r, self.base_dir) for r in self.settings.scenarios]

    @property
    def own_set(self) -> list[str]:
        """The file's own ``set`` (``settings.set`` without the command line's ``--set``, which follow it)."""
        return self.settings.set[: len(self.settings.set) - len(self.overrides)]

    def override_origin(self, i: int) -> str:
        """Where the ``i``-th entry of ``settings.set`` comes from: the file's ``set`` or ``--set``."""
        return f"{self.path}: set[{i}]" if i < len(self.own_set) else f"--set {self.settings.set[i]}"


def load_study(path: str | Path, overrides: list[str] | None = None, base_dir: str | Path | None = None) -> Study:
    """Read and validate a study file; ``ScenarioError`` lists every problem with the file and key.
    ``overrides`` (``section.key=value``) are added to the study's ``set``: applied to every run.
    ``base_dir``: where relative scenario paths start (default: the study file's folder; a study's
    copy in its result folder names the original's).

    A study folder's own ``study.toml`` (its ``study.json`` beside it) is the study as it ran: its
    relative paths resolve from the original's folder, its ``--set`` overrides apply again unless
    ``overrides`` are given (they replace them), and ``kept_in`` names the folder (a rerun's default)."""
    path = Path(path)
    record = kept_copy_record(path) if base_dir is None else None
    if record is not None:
        base_dir = record["base_dir"]
        if not overrides and isinstance(record.get("cli_set"), list):
            overrides = [str(o) for o in record["cli_set"]]
    try:
        text = path.read_bytes().decode("utf-8").removeprefix("\ufeff")  # a byte-order mark is no key
    except OSError as exc:
        raise ScenarioError(f"{path}: cannot read the study file: {exc.strerror}") from exc
    except UnicodeDecodeError as exc:
        raise ScenarioError(f"{path}: not a UTF-8 text file") from exc
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{path}: TOML syntax error: {exc}") from exc
    scenario_sections = {"extends", "simulation", "robot", "friction", "cell", "environment", "controller", "output"}
    if "design" not in data and "scenarios" not in data and scenario_sections & set(data):
        raise ScenarioError(
            f"{path}: this is a scenario file (it has {', '.join(sorted(scenario_sections & set(data)))} and no "
            "[design] or scenarios): run it with `biobot-cosim run`, or name it in a study's scenarios"
        )
    try:
        settings = StudySettings.model_validate(data)
    except ValidationError as exc:
        errors = _one_per_union(exc.errors())
        problems = [p for err in errors for p in describe_problem(err, str(path), root=StudySettings)]
        raise ScenarioError(list(dict.fromkeys(problems))) from None
    if overrides:
        settings = settings.model_copy(update={"set": [*settings.set, *overrides]})
    study = Study(path.resolve(), settings, text, overrides, Path(base_dir) if base_dir is not None else None)
    if record is not None:
        study.kept_in = path.parent.resolve()
        study.source = Path(record.get("source") or path).resolve()
    problems = []
    why = check_name(settings.name)
    if why:
        problems.append(f"{path}: name: {why} (it names the study's folder)")
    seen: dict[Path, str] = {}
    try:
        bases = study.base_paths()
    except ScenarioError as exc:
        raise ScenarioError([f"{path}: scenarios: {p}" for p in exc.problems]) from None
    for ref, p in zip(settings.scenarios, bases, strict=True):
        if not p.exists():
            problems.append(f"{path}: scenarios: {p} not found")
        elif p.resolve() in seen:
            problems.append(
                f"{path}: scenarios: {ref!r} is the same file as {seen[p.resolve()]!r}: list each base scenario once"
            )
        else:
            seen[p.resolve()] = ref
    keys_set: dict[str, int] = {}
    for i, item in enumerate(settings.set):
        key = item.split("=", 1)[0].strip()
        own = i < len(study.own_set)  # a --set over the file's own set is what --set is for: it wins
        earlier = next(
            (j for k, j in keys_set.items() if key and overlaps(k, key) and (j < len(study.own_set)) == own), None
        )
        if earlier is not None:
            problems.append(
                f"{study.override_origin(i)}: sets {key} again ({study.override_origin(earlier)} did): once each"
            )
        keys_set[key] = i
        if settings.duration_s is not None and overlaps(key, "simulation.duration_s") and i < len(study.own_set):
            problems.append(f"{study.override_origin(i)}: sets {key}, and duration_s sets it too: drop one")
        for j, v in enumerate(settings.design.variables):
            hit = next((k for k in v.key_paths() if key and overlaps(k, key)), None)
            if hit is not None:
                problems.append(
                    f"{study.override_origin(i)}: sets {key}, which design.variables[{j}] ({v.name}) varies "
                    f"({hit}): drop one of them"
                )
    if problems:
        raise ScenarioError(problems)
    return study


def common_overrides(study: Study) -> tuple[list[str], list[str]]:
    """The overrides of every run and where each comes from: the file's ``set``, its ``duration_s``,
    then ``--set`` (last: the command line wins)."""
    # the file's own paths (a controller's class, an FMU, a grid) from its folder, as its scenarios' are;
    # the command line's --set from the working folder
    common = [override_with_paths_from(item, study.base_dir) for item in study.own_set]
    labels = [study.override_origin(i) for i in range(len(common))]
    if study.settings.duration_s is not None:
        common.append(f"simulation.duration_s={study.settings.duration_s!r}")
        labels.append(f"{study.path}: duration_s")
    common += study.overrides
    labels += ["--set"] * len(study.overrides)
    return common, labels
