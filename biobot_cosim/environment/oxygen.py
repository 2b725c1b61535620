"""The oxygen field the robot crawls through, and the target it may be sent to.

Three kinds, in world coordinates (x: the robot's heading at heading 0, y: to its left, metres;
the rod midpoint starts at the origin), O2 normalised (1 = the reference level):

- ``linear`` (the paper's): O2 = O2_ref + dO2_dx_per_m * x_lat + dO2_dy_per_m * y_fwd with x_lat = -y
  (to the right) and y_fwd = x, the paper's lateral gradient Dx and one along the heading.
- ``radial``: a hypoxic core, as around a tumour: O2 rises linearly from O2_min at the centre to
  O2_ref at ``radius_m`` and stays at O2_ref beyond it; its gradient is (O2_ref - O2_min) / radius
  pointing away from the centre inside the radius, zero outside.
- ``grid``: values on a regular grid read from a CSV or NPY file (rows along y from y_min,
  columns along x from x_min) spanning ``grid_x_m`` x ``grid_y_m``, bilinear between the nodes;
  a point outside the extent is an error that names the point and the extent.
- ``tissue``: a hypoxic core in tissue, in mmHg (docs/navigation.md): pO2 rises linearly from
  ``pO2_core_mmHg`` (a tumour's median, about 10 mmHg) at the centre to ``pO2_normal_mmHg`` (normal
  tissue's median, about 46 mmHg) at ``radius_m`` and stays there; plus, optionally, Gaussian noise of
  ``noise_mmHg`` (its standard deviation) correlated over ``noise_correlation_m`` (about the O2 diffusion
  distance, 100-150 um), seeded by ``noise_seed``. O2 is normalised by ``pO2_normal_mmHg``: 1 is normal
  tissue (so ``O2_ref`` must be 1).

``OxygenSettings`` are the ``[environment]`` keys; ``field_from`` builds the field they describe.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Literal

import numpy as np
from pydantic import BaseModel, BeforeValidator, ConfigDict, Field, model_validator

CONFIG = ConfigDict(strict=True, allow_inf_nan=False, extra="forbid")
KINDS = ("linear", "radial", "grid", "tissue")
NOISE_TILE_NODES = 512  # the noise of a tissue field: a periodic tile of 512 x 512 nodes, 4 per correlation length
# [min, max] from a TOML array (strict mode takes tuples only)
Span = Annotated[tuple[float, float], BeforeValidator(lambda v: tuple(v) if isinstance(v, list) else v)]


class OutsideFieldError(ValueError):
    """A point lies outside the extent of a grid field."""


class OxygenSettings(BaseModel):
    """The O2 field and the navigation target (``[environment]``)."""

    model_config = CONFIG

    kind: Literal["linear", "radial", "grid", "tissue"] = Field(
        "linear", description="the field's kind: linear, radial, grid, tissue"
    )
    O2_ref: float = Field(
        1.0, ge=0, le=1e6, description="linear: O2 at the origin; radial: O2 at and beyond radius_m [1, normalised]"
    )
    dO2_dx_per_m: float = Field(0.0, ge=-1e6, le=1e6, description="linear: lateral gradient (to the right)")
    dO2_dy_per_m: float = Field(0.0, ge=-1e6, le=1e6, description="linear: gradient along the initial heading")
    centre_x_m: float = Field(0.0, ge=-10.0, le=10.0, description="radial: the core's centre, world x")
    centre_y_m: float = Field(0.0, ge=-10.0, le=10.0, description="radial: the core's centre, world y (left)")
    radius_m: float = Field(3e-3, gt=0, le=10.0, description="radial: O2 rises from O2_min to O2_ref over this")
    O2_min: float = Field(0.0, ge=0, le=1e6, description="radial: O2 at the centre [1]")
    grid_file: str | None = Field(
        None, description="grid: a CSV or NPY file of O2 values, rows along y, columns along x (relative: to the file)"
    )
    grid_x_m: Span | None = Field(None, description="grid: [x_min, x_max] of the first/last column")
    grid_y_m: Span | None = Field(None, description="grid: [y_min, y_max] of the first/last row")
    pO2_normal_mmHg: float = Field(
        46.0, gt=0, le=800.0, description="tissue: pO2 of normal tissue, at and beyond radius_m (O2 = 1) [mmHg]"
    )
    pO2_core_mmHg: float = Field(10.0, ge=0, le=800.0, description="tissue: pO2 at the core's centre [mmHg]")
    noise_mmHg: float = Field(0.0, ge=0, le=800.0, description="tissue: standard deviation of the spatial noise [mmHg]")
    noise_correlation_m: float = Field(
        140e-6, ge=1e-6, le=0.01, description="tissue: the noise's correlation length (Gaussian kernel sigma)"
    )
    noise_seed: int = Field(0, ge=0, le=2**31 - 1, description="tissue: the noise's seed")
    target_x_m: float | None = Field(None, ge=-10.0, le=10.0, description="navigation target, world x (unset: none)")
    target_y_m: float | None = Field(None, ge=-10.0, le=10.0, description="navigation target, world y")
    target_radius_m: float = Field(
        5e-4, gt=0, le=10.0, description="the target counts as reached when the rod midpoint comes this close"
    )

    @model_validator(mode="after")
    def _consistent(self):
        if self.kind == "radial" and self.O2_min > self.O2_ref:
            raise ValueError(f"O2_min: {self.O2_min} is above O2_ref = {self.O2_ref} (a core must be hypoxic)")
        if self.kind == "grid":
            for key in ("grid_file", "grid_x_m", "grid_y_m"):
                if getattr(self, key) is None:
                    raise ValueError(f"{key}: required with kind = 'grid'")
        for key in ("grid_x_m", "grid_y_m"):
            span = getattr(self, key)
            if span is not None and not span[0] < span[1]:
                raise ValueError(f"{key}: {list(span)} must be [min, max] with min < max")
        if self.kind == "tissue":
            if self.pO2_core_mmHg > self.pO2_normal_mmHg:
                raise ValueError(
                    f"pO2_core_mmHg: {self.pO2_core_mmHg} is above pO2_normal_mmHg = {self.pO2_normal_mmHg} "
                    "(a core must be hypoxic)"
                )
            if self.O2_ref != 1.0:
                raise ValueError(
                    f"O2_ref: {self.O2_ref}: a tissue field is normalised by pO2_normal_mmHg, O2_ref must be 1"
                )
        if (self.target_x_m is None) != (self.target_y_m is None):
            raise ValueError("target_x_m: set target_x_m and target_y_m together")
        return self

    @property
    def target_m(self) -> tuple[float, float] | None:
        return None if self.target_x_m is None else (self.target_x_m, self.target_y_m)


@dataclass(frozen=True)
class LinearField:
    """The paper's field in the frame of the start heading: x_lat to its right, y_fwd along it."""

    O2_ref: float
    dO2_dx_per_m: float
    dO2_dy_per_m: float
    start_heading_rad: float = 0.0

    def __post_init__(self):
        c, s = math.cos(self.start_heading_rad), math.sin(self.start_heading_rad)
        forward, right = np.array([c, s]), np.array([s, -c])
        object.__setattr__(self, "_g", self.dO2_dx_per_m * right + self.dO2_dy_per_m * forward)

    @property
    def uniform(self) -> bool:
        return not (self.dO2_dx_per_m or self.dO2_dy_per_m)

    def value(self, xy_m) -> np.ndarray:
        return self.O2_ref + np.atleast_2d(xy_m) @ self._g

    def gradient(self, xy_m) -> np.ndarray:
        """dO2/dx, dO2/dy [1/m] (world axes) at each point."""
        return np.tile(self._g, (len(np.atleast_2d(xy_m)), 1))


@dataclass(frozen=True)
class RadialField:
    O2_ref: float
    O2_min: float
    centre_m: tuple[float, float]
    radius_m: float

    def value(self, xy_m) -> np.ndarray:
        r = np.hypot(*(np.atleast_2d(xy_m) - self.centre_m).T)
        return self.O2_min + (self.O2_ref - self.O2_min) * np.minimum(r / self.radius_m, 1.0)

    def gradient(self, xy_m) -> np.ndarray:
        d = np.atleast_2d(xy_m) - self.centre_m
        r = np.hypot(*d.T)
        slope = np.where(r < self.radius_m, (self.O2_ref - self.O2_min) / self.radius_m, 0.0)
        with np.errstate(invalid="ignore", divide="ignore"):
            unit = np.where(r[:, None] > 0, d / r[:, None], 0.0)
        return slope[:, None] * unit


def bilinear(v: np.ndarray, i0, i1, j0, j1, u, w) -> np.ndarray:
    """Values of the node table ``v`` (rows j, columns i) between columns i0, i1 and rows j0, j1 at the
    fractions u (along i) and w (along j)."""
    return (1 - w) * ((1 - u) * v[j0, i0] + u * v[j0, i1]) + w * ((1 - u) * v[j1, i0] + u * v[j1, i1])


@dataclass(frozen=True)
class GridField:
    values: np.ndarray  # (ny, nx)
    x_m: tuple[float, float]
    y_m: tuple[float, float]
    source: str = "grid"

    def _cells(self, xy_m):
        xy = np.atleast_2d(xy_m)
        ny, nx = self.values.shape
        fx = (xy[:, 0] - self.x_m[0]) / (self.x_m[1] - self.x_m[0]) * (nx - 1)
        fy = (xy[:, 1] - self.y_m[0]) / (self.y_m[1] - self.y_m[0]) * (ny - 1)
        eps = 1e-9
        outside = (fx < -eps) | (fx > nx - 1 + eps) | (fy < -eps) | (fy > ny - 1 + eps) | ~np.isfinite(fx + fy)
        if outside.any():
            p = xy[np.flatnonzero(outside)[0]]
            raise OutsideFieldError(
                f"{self.source}: the point ({p[0] * 1e3:.4g}, {p[1] * 1e3:.4g}) mm lies outside the grid's extent "
                f"x {self.x_m[0] * 1e3:g}..{self.x_m[1] * 1e3:g} mm, y {self.y_m[0] * 1e3:g}..{self.y_m[1] * 1e3:g} mm"
            )
        i = np.clip(np.floor(fx).astype(int), 0, nx - 2)
        j = np.clip(np.floor(fy).astype(int), 0, ny - 2)
        return i, j, fx - i, fy - j

    def value(self, xy_m) -> np.ndarray:
        i, j, u, w = self._cells(xy_m)
        return bilinear(self.values, i, i + 1, j, j + 1, u, w)

    def gradient(self, xy_m) -> np.ndarray:
        i, j, u, w = self._cells(xy_m)
        v = self.values
        ny, nx = v.shape
        hx = (self.x_m[1] - self.x_m[0]) / (nx - 1)
        hy = (self.y_m[1] - self.y_m[0]) / (ny - 1)
        gx = ((1 - w) * (v[j, i + 1] - v[j, i]) + w * (v[j + 1, i + 1] - v[j + 1, i])) / hx
        gy = ((1 - u) * (v[j + 1, i] - v[j, i]) + u * (v[j + 1, i + 1] - v[j, i + 1])) / hy
        return np.stack([gx, gy], axis=1)


@dataclass(frozen=True)
class TissueField:
    """A hypoxic core in tissue (``kind = "tissue"``), normalised by the normal tissue's pO2."""

    pO2_normal_mmHg: float
    pO2_core_mmHg: float
    centre_m: tuple[float, float]
    radius_m: float
    noise_mmHg: float = 0.0
    noise_correlation_m: float = 140e-6
    noise_seed: int = 0

    def __post_init__(self):
        core = RadialField(1.0, self.pO2_core_mmHg / self.pO2_normal_mmHg, self.centre_m, self.radius_m)
        object.__setattr__(self, "_core", core)
        noise = None
        if self.noise_mmHg > 0:
            noise = noise_tile(self.noise_correlation_m, self.noise_seed) * (self.noise_mmHg / self.pO2_normal_mmHg)
        object.__setattr__(self, "_noise", noise)

    @property
    def tile_m(self) -> float:
        """The side of the noise's periodic tile [m]."""
        return NOISE_TILE_NODES * self.noise_correlation_m / 4

    def _noise_at(self, xy) -> np.ndarray:
        n, h = NOISE_TILE_NODES, self.noise_correlation_m / 4
        fx, fy = xy[:, 0] / h, xy[:, 1] / h
        i, j = np.floor(fx).astype(np.int64), np.floor(fy).astype(np.int64)
        u, w = fx - i, fy - j
        return bilinear(self._noise, i % n, (i + 1) % n, j % n, (j + 1) % n, u, w)  # the tile repeats

    def value(self, xy_m) -> np.ndarray:
        xy = np.atleast_2d(xy_m)
        o2 = self._core.value(xy)
        if self._noise is not None:
            o2 = np.maximum(o2 + self._noise_at(xy), 0.0)
        return o2

    def gradient(self, xy_m) -> np.ndarray:
        """The core's gradient (the noise's is left out: it is what a sensor cannot average away)."""
        return self._core.gradient(xy_m)


_TILES: dict[tuple[float, int], np.ndarray] = {}


def noise_tile(correlation_m: float, seed: int) -> np.ndarray:
    """A periodic tile of Gaussian noise, standard deviation 1, correlated by a Gaussian kernel of standard
    deviation ``correlation_m`` (white noise filtered in Fourier space), on NOISE_TILE_NODES^2 nodes spaced a
    quarter of the correlation length; seeded, and kept per process (a study's runs share it)."""
    key = (float(correlation_m), int(seed))
    if key not in _TILES:
        n, h = NOISE_TILE_NODES, correlation_m / 4
        white = np.random.default_rng(seed).standard_normal((n, n))
        k = 2 * np.pi * np.fft.fftfreq(n, d=h)
        kx, ky = np.meshgrid(k, k)
        kernel = np.exp(-0.5 * (kx**2 + ky**2) * correlation_m**2)
        tile = np.fft.ifft2(np.fft.fft2(white) * kernel).real
        tile = (tile - tile.mean()) / tile.std()
        if len(_TILES) >= 8:
            del _TILES[next(iter(_TILES))]
        _TILES[key] = tile
    return _TILES[key]


def load_grid(path: str | Path) -> np.ndarray:
    """The O2 values of a grid file (CSV: comma-separated numbers; NPY), checked.

    Raises:
        ValueError: unreadable, not a 2-D array of at least 2 x 2, or with negative or non-finite values;
            the message names the file.
    """
    path = Path(path)
    if path.is_dir():
        raise ValueError(f"{path}: is a folder, not a grid file (.csv or .npy)")
    if not path.is_file():
        raise ValueError(f"{path}: no such grid file")
    suffix = path.suffix.lower()
    if suffix not in (".npy", ".csv", ".txt"):
        raise ValueError(f"{path}: a grid file must be .csv or .npy")
    try:
        with warnings.catch_warnings():  # numpy warns of an empty file; the size check below says it
            warnings.simplefilter("ignore")
            values = np.load(path, allow_pickle=False) if suffix == ".npy" else np.loadtxt(path, delimiter=",", ndmin=2)
    except OSError as exc:
        raise ValueError(f"{path}: cannot read the grid file: {exc.strerror or exc}") from None
    except ValueError as exc:
        if suffix == ".npy":  # numpy's own message suggests unpickling, which is not the problem
            raise ValueError(f"{path}: not a table of numbers (not a .npy array file of numbers)") from None
        raise ValueError(f"{path}: not a table of numbers: {exc}") from None
    values = np.asarray(values, dtype=float)
    if values.ndim != 2 or min(values.shape) < 2:
        raise ValueError(f"{path}: a grid needs a 2-D table of at least 2 x 2 values, got shape {values.shape}")
    if not np.all(np.isfinite(values)) or values.min() < 0:
        raise ValueError(f"{path}: grid values must be finite and >= 0")
    return values


def field_from(settings: OxygenSettings, start_heading_rad: float = 0.0):
    """The field ``settings`` describe (a grid's file is read here); a linear field's axes follow the
    robot's start heading, the others are fixed in the world."""
    if settings.kind == "linear":
        return LinearField(settings.O2_ref, settings.dO2_dx_per_m, settings.dO2_dy_per_m, start_heading_rad)
    if settings.kind == "radial":
        centre = (settings.centre_x_m, settings.centre_y_m)
        return RadialField(settings.O2_ref, settings.O2_min, centre, settings.radius_m)
    if settings.kind == "tissue":
        return TissueField(
            settings.pO2_normal_mmHg,
            settings.pO2_core_mmHg,
            (settings.centre_x_m, settings.centre_y_m),
            settings.radius_m,
            settings.noise_mmHg,
            settings.noise_correlation_m,
            settings.noise_seed,
        )
    values = load_grid(settings.grid_file)
    return GridField(values, tuple(settings.grid_x_m), tuple(settings.grid_y_m), source=str(settings.grid_file))


def field_image(
    settings: dict | OxygenSettings, x_mm, y_mm, n: int = 160, start_heading_rad: float = 0.0
) -> np.ndarray | None:
    """O2 on an n x n grid over x_mm x y_mm (rows along y), NaN outside a grid field; None when the
    settings describe no field that can be built (a grid file that moved) or a uniform one."""
    try:
        env = settings if isinstance(settings, OxygenSettings) else OxygenSettings.model_validate(settings)
        field = field_from(env, start_heading_rad)
    except ValueError:
        return None
    gx, gy = np.meshgrid(np.linspace(*x_mm, n), np.linspace(*y_mm, n))
    pts = np.column_stack([gx.ravel(), gy.ravel()]) * 1e-3
    try:
        values = field.value(pts)
    except OutsideFieldError:
        values = np.array([_value_or_nan(field, p) for p in pts])
    values = values.reshape(gx.shape)
    return None if np.nanmax(values) - np.nanmin(values) < 1e-12 else values


def _value_or_nan(field, p) -> float:
    try:
        return float(field.value(p)[0])
    except OutsideFieldError:
        return float("nan")


def heading_error_rad(heading_rad, rod_xy_m, target_m) -> np.ndarray:
    """The angle from the body's heading to the direction of the target, wrapped to (-pi, pi]
    (positive: the target lies to the left)."""
    xy = np.atleast_2d(rod_xy_m)
    bearing = np.arctan2(target_m[1] - xy[:, 1], target_m[0] - xy[:, 0])
    return (bearing - np.asarray(heading_rad) + math.pi) % (2 * math.pi) - math.pi
