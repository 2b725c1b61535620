"""Python values as TOML text (the foundation: the scenario's overrides, generated variable tables)."""

from __future__ import annotations

import math
import re
import sys
from collections.abc import Mapping
from pathlib import Path

_BARE_KEY = re.compile(r"^[A-Za-z0-9_-]+$")


def toml_literal(value) -> str:
    """``value`` as TOML text: the value part of an override (``section.key=<this>``).

    Numbers (NaN and infinities as TOML's ``nan``, ``inf``; the schema refuses them with its own
    message), bools, strings (quoted and escaped), paths (as strings), lists and tuples (arrays) and
    mappings (inline tables) nest freely; NumPy scalars are their Python values.

    Raises:
        TypeError: a value TOML cannot hold (None, an object), naming its type.
    """
    np = sys.modules.get("numpy")  # NumPy values are their Python ones (numpy is not imported for this)
    if np is not None and isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if math.isnan(value):
            return "nan"
        if math.isinf(value):
            return "inf" if value > 0 else "-inf"
        return repr(value)
    if isinstance(value, str | Path):
        text = str(value)
        out = "".join(
            {"\\": "\\\\", '"': '\\"', "\n": "\\n", "\t": "\\t", "\r": "\\r"}.get(c)
            or (f"\\u{ord(c):04x}" if ord(c) < 0x20 or ord(c) == 0x7F else c)
            for c in text
        )
        return f'"{out}"'
    if isinstance(value, Mapping):
        parts = []
        for k, v in value.items():
            key = str(k)
            bare = _BARE_KEY.fullmatch(key)  # fullmatch: `$` would let a trailing newline pass ("0\\n")
            parts.append(f"{key if bare else toml_literal(key)} = {toml_literal(v)}")
        return "{" + ", ".join(parts) + "}"
    if isinstance(value, list | tuple) or (np is not None and isinstance(value, np.ndarray)):
        return "[" + ", ".join(toml_literal(v) for v in value) + "]"
    raise TypeError(f"{type(value).__name__} {value!r} has no TOML form (give a number, bool, string, list or dict)")
