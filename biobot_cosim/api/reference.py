"""The API reference: HTML pages of the public names (``biobot_cosim.__all__``), made by pdoc (a
development dependency) from their docstrings.

``make docs`` runs ``python -m biobot_cosim.api.reference docs/api``; the tests build it into a
temporary folder and check that every public name is in it.
"""

from __future__ import annotations

import sys
from pathlib import Path


def write_reference(out_dir: str | Path) -> list[Path]:
    """Write the API reference (``index.html``, ``biobot_cosim.html``, ``search.js``) into ``out_dir``;
    the files written.

    Raises:
        OutputError: ``out_dir`` cannot be written.
        ImportError: pdoc is not installed (``pip install -e '.[dev]'``).
    """
    import pdoc
    import pdoc.render

    import biobot_cosim

    from ..paths import make_output_dir

    out = make_output_dir(out_dir, "API reference folder")
    for name in biobot_cosim.__all__:  # the lazily imported names, resolved: pdoc reads the module's dict
        getattr(biobot_cosim, name)
    pdoc.render.configure(docformat="google", footer_text=f"biobot-cosim {biobot_cosim.__version__}", show_source=False)
    pdoc.pdoc("biobot_cosim", r"!biobot_cosim\..*", output_directory=out)  # the top level only
    return sorted(p for p in out.iterdir() if p.is_file())


def main(argv: list[str] | None = None) -> int:
    args = sys.argv[1:] if argv is None else argv
    if len(args) != 1:
        print("usage: python -m biobot_cosim.api.reference OUT_DIR", file=sys.stderr)
        return 2
    for p in write_reference(args[0]):
        print(f"wrote {p}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
