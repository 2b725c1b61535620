"""Reading a model: a CellML (1.0, 1.1, 2.0) or Myokit ``.mmt`` file in, through Myokit.

Takes the model file's path; gives the Myokit model and its protocol (``load_model``), or an
``ImportFailure`` that names the file. A CellML file is read as XML first: units defined in terms of
themselves are refused here (``check_units_network``), before libCellML's validator (which recursed
through them into a segmentation fault) and Myokit see it; a CellML 2.0 file then goes through
libCellML's validator where libCellML is installed (``validate_cellml2``). No CellML parser of its own.
"""

from __future__ import annotations

from pathlib import Path

from .common import ImportFailure


def load_model(path: str | Path):
    """The model in ``path`` (``.mmt``, or CellML 1.0 / 1.1 / 2.0) and its protocol (or None)."""
    try:
        import myokit
        import myokit.formats
    except ImportError as exc:
        raise ImportFailure(
            f"{path}: importing a cell model needs Myokit: pip install 'biobot-cosim[cellml]' (or myokit)"
        ) from exc

    path = Path(path)
    if not path.is_file():
        raise ImportFailure(f"{path}: {'a folder, not a model file' if path.is_dir() else 'no such file'}")
    try:
        if path.suffix == ".mmt":
            model, protocol, _ = myokit.load(str(path))
            if model is None:
                raise ImportFailure(f"{path}: the file holds no [[model]] section")
        else:
            check_units_network(path)
            validate_cellml2(path)
            model, protocol = myokit.formats.importer("cellml").model(str(path)), None
        model.validate()
    except ImportFailure:
        raise
    except Exception as exc:  # myokit's parse, CellML validation and model errors
        if "bound to time" in str(exc) or isinstance(exc, myokit.MissingTimeVariableError):
            raise ImportFailure(f"{path}: the model has no time variable (no variable bound to time)") from exc
        what = "fails validation" if path.suffix != ".mmt" else "cannot be read"
        text = " ".join(str(exc).split())
        raise ImportFailure(f"{path}: {what}: {type(exc).__name__}: {text}") from exc
    if model.time() is None:
        raise ImportFailure(f"{path}: the model has no time variable (no variable bound to time / of integration)")
    if model.time().unit() is None:
        raise ImportFailure(f"{path}: time variable {model.time().qname()}: declares no unit (give it one, e.g. ms)")
    return model, protocol


def _local(tag) -> str:
    return tag.rpartition("}")[2] if isinstance(tag, str) else ""


def check_units_network(path: Path) -> None:
    """Refuse a CellML file whose units are defined in terms of themselves (``uM`` of ``uM``, or
    ``uM`` -> ``nM`` -> ``uM``), read here before libCellML and Myokit see it: libCellML's validator
    recurses through such units without end (a segmentation fault, exit 139) where variables of those
    units are connected. A units reference resolves as CellML scopes it: a component's own units (CellML
    1.0 / 1.1), then the model's; other names are built in or undefined (the validators name those)."""
    import xml.etree.ElementTree as ET

    try:
        root = ET.parse(path).getroot()
    except ET.ParseError as exc:
        raise ImportFailure(f"{path}: fails validation: not well-formed XML: {exc}") from None
    except OSError as exc:
        raise ImportFailure(f"{path}: cannot be read: {exc.strerror or exc}") from None

    def units_of(parent) -> dict:
        return {
            u.get("name"): [c.get("units") for c in u if _local(c.tag) == "unit"]
            for u in parent
            if _local(u.tag) == "units" and u.get("name")
        }

    model_units = units_of(root)
    tables = {None: model_units}
    tables.update({c.get("name"): units_of(c) for c in root if _local(c.tag) == "component" and c.get("name")})

    def resolve(scope, name):
        # the definition (scope, name) that a reference in ``scope`` names; None: built in or undefined
        if scope is not None and name in tables[scope]:
            return (scope, name)
        return (None, name) if name in model_units else None

    done: set = set()  # definitions whose every path ends in built-in units
    for scope, table in tables.items():
        for name in table:
            start = (scope, name)
            if start in done:
                continue
            # depth first: a definition met again on the current trail closes a cycle
            trail, on_trail = [start], {start}
            stack = [iter(table[name])]
            while stack:
                ref = next(stack[-1], None)
                if ref is None:
                    stack.pop()
                    done.add(trail[-1])
                    on_trail.discard(trail.pop())
                    continue
                target = resolve(trail[-1][0], ref)
                if target is None or target in done:
                    continue
                if target in on_trail:
                    names = [n for _, n in trail[trail.index(target) :]] + [target[1]]
                    where = f" of component {target[0]!r}" if target[0] is not None else ""
                    raise ImportFailure(
                        f"{path}: units {target[1]!r}{where}: defined in terms of itself "
                        f"({' -> '.join(names)}); define it from other units"
                    )
                trail.append(target)
                on_trail.add(target)
                stack.append(iter(tables[target[0]][target[1]]))


def validate_cellml2(path: Path) -> None:
    """A CellML 2.0 file through libCellML's validator too, where libCellML is installed (Myokit's
    importer checks the structure; libCellML also checks units, connections and the mathematics)."""
    text = path.read_text(errors="replace")
    if "http://www.cellml.org/cellml/2.0#" not in text:
        return
    try:
        import libcellml
    except ImportError:
        return
    parser = libcellml.Parser(False)
    cellml_model = parser.parseModel(text)
    validator = libcellml.Validator()
    validator.validateModel(cellml_model)
    errors = [c.issue(i) for c in (parser, validator) for i in range(c.issueCount())]
    errors = [e for e in errors if e.level() == libcellml.Issue.Level.ERROR]
    if errors:
        more = f" (and {len(errors) - 1} more)" if len(errors) > 1 else ""
        raise ImportFailure(f"{path}: fails validation (libCellML): {' '.join(errors[0].description().split())}{more}")
