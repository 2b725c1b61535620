"""Generated blocks in the committed docs: the lines between ``<!-- NAME: begin -->`` and ``<!-- NAME: end -->``
replaced by what a command measured, headed by the command, the date and the machine."""

from __future__ import annotations

import os
import platform
import time
from pathlib import Path


def machine() -> str:
    """This machine in a few words: its cores and CPU model (a timing means little without them)."""
    model = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return f"{os.cpu_count()} cores, {model}"


def markers(name: str) -> tuple[str, str]:
    return f"<!-- {name}: begin -->", f"<!-- {name}: end -->"


def splice(text: str, begin: str, end: str, block: str) -> str | None:
    """``text`` with what lies from ``begin`` to ``end`` (the markers included) replaced by ``block``; None
    where ``text`` has not both markers."""
    if begin not in text or end not in text:
        return None
    head, rest = text.split(begin, 1)
    return head + block + rest.split(end, 1)[1]


def write_block(doc: Path, name: str, lines: list[str], header: str) -> None:
    """Replace block ``name`` of ``doc`` by ``header`` and ``lines``; SystemExit naming the markers if the doc
    has none (a block is placed by hand once, then only rewritten)."""
    begin, end = markers(name)
    text = splice(doc.read_text(), begin, end, "\n".join([begin, header, "", *lines, "", end]))
    if text is None:
        raise SystemExit(f"{doc}: no {begin} ... {end} markers")
    doc.write_text(text)


def measured_by(command: str) -> str:
    """The header of a block a benchmark writes: the command, the date, the machine."""
    return f"Written by `{command}` on {time.strftime('%Y-%m-%d')} ({machine()}); do not edit by hand."


def publish(blocks: dict[str, list[str]], doc: Path, command: str, write: bool) -> None:
    """What a benchmark or table script ends with: print each block's lines; with ``write`` (its --docs),
    write each into ``doc`` as the block of that name, headed by ``measured_by(command)``."""
    print("\n\n".join("\n".join(lines) for lines in blocks.values()))
    if write:
        header = measured_by(command)
        for name, lines in blocks.items():
            write_block(doc, name, lines, header)
        print(f"wrote {doc}")


def docs_main(argv, description: str, doc: Path, command: str, blocks) -> int:
    """The whole ``main`` of a script that measures figures and, with ``--docs``, writes them into ``doc``:
    the arguments parsed first (``--help`` computes nothing), then ``blocks()`` ({name: lines}) computed and
    published (``publish``)."""
    import argparse

    ap = argparse.ArgumentParser(description=description)
    ap.add_argument("--docs", action="store_true", help=f"write the figures into docs/{doc.name}")
    args = ap.parse_args(argv)
    publish(blocks(), doc, command, args.docs)
    return 0
