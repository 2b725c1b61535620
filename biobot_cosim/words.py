"""How a message names the caller's options: the command line's flags or the Python API's arguments.

Every layer writes its messages in the command line's words (``-o``, ``--set``, ``--overwrite``);
``Words`` says how the caller names them. ``CLI_WORDS`` leaves a message as it is; ``API_WORDS``
puts the API's arguments in their place (``output=``, ``set['key']``, ``overwrite=True``). One record
for the run folders (``results.store``), the films and the studies, so that a message says the same
thing the same way wherever it comes from.
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from dataclasses import dataclass

_API_WORDS = [  # (the command line's words, the API's), as regular expressions, in this order
    (r"use another -o\b", "pass another output="),
    (r"\(give the folder a study wrote, -o\)", "(give the folder a study wrote, output=)"),
    (r"run the same command again", "call study() again with the same arguments"),
    (r"--workers (-?\d+)", r"workers=\1"),
    (r"--max-runs (-?\d+)", r"max_runs=\1"),
    (r"--max-runs N", "max_runs=N"),
    (r"--retry-failed", "retry_failed=True"),
    (r"--scheduler\b", "scheduler="),
    (r"--workers\b", "workers="),
    (r"--set\b", "set="),
]


def overrides_in_api_words(text: str, items, named: Mapping[str, str] | None = None) -> str:
    """``text`` (a message that names overrides as ``--set 'key=value'``) in the Python API's words: each
    of ``items`` (``section.key=value``) as ``set['key']``, or as ``named[item]`` where the API took it
    under an argument of its own (``duration_s=5.0``). A longer item first: no partial replacement."""
    named = named or {}
    for item in sorted(items, key=len, reverse=True):
        api = named.get(item, f"set[{item.split('=', 1)[0].strip()!r}]")
        text = text.replace(f"--set {item!r}", api).replace(f"--set {item}", api)
    return text


@dataclass(frozen=True)
class Words:
    """How the caller names its options: the command line's flags (``api`` False: a message stays as the
    layers write it) or the Python API's arguments (``api`` True)."""

    api: bool = False

    @property
    def overwrite(self) -> str:
        """How to go on where a folder holds results: the option that replaces them."""
        return "pass overwrite=True to replace them" if self.api else "use --overwrite to replace them"

    @property
    def overwrite_option(self) -> str:
        """The option that replaces a file, as a clause's start (``<it> to replace it``)."""
        return "pass overwrite=True" if self.api else "--overwrite"

    @property
    def other(self) -> str:
        """How to go on where a run's folder is taken: another folder."""
        return "give another folder" if self.api else "use another -o"

    def reword(self, text: str, overrides: list[str] | tuple = (), scheduler: str | None = None) -> str:
        """``text`` (a message in the command line's words) in this caller's words. ``overrides``: the
        ``set`` items as given (``section.key=value``); ``scheduler``: its address."""
        if not self.api:
            return text
        text = overrides_in_api_words(text, overrides)
        if scheduler is not None:
            for form in (repr(scheduler), scheduler):
                text = text.replace(f"--scheduler {form}", f"scheduler={scheduler!r}")
        for cli, api in _API_WORDS:
            text = re.sub(cli, api, text)
        return text


CLI_WORDS = Words()
API_WORDS = Words(api=True)
