"""``compare``: runs' metrics beside the paper's, as the report's comparison table
(``results.report.comparison_tables``), as a pandas DataFrame."""

from __future__ import annotations

from pathlib import Path


def compare(*results, **named):
    """The paper's headline metrics of several runs, each beside the paper's value for its condition.

    Args:
        *results: ``Result`` objects, labelled by their scenario's name (a repeated name gets
            `` (2)``, `` (3)``, ...).
        **named: more ``Result`` objects, labelled by the keyword: ``compare(vs, tref_12=r)``.

    Returns:
        A pandas DataFrame with one row per metric of ``results/paper_targets.toml`` (``speed_um_s``,
        ``distance_mm``, ``heading_rate_deg_s``, ...) and, per run, the columns ``(label, "ours")``,
        ``(label, "paper")`` (None where the paper has no value for that condition) and
        ``(label, "ratio")`` (ours / paper). The paper's value is the one of the condition the run's
        scenario is named after (AS, VS, AG, VG). ``.attrs["notes"]``: what the reader must know of
        each run (incomplete, shorter than the paper's 60 s, ...).

    Raises:
        TypeError: no argument, or one that is not a ``Result``.
        ValueError: a keyword that is also the name of a run given without one (``compare(vs, VS=as_)``):
            one label, one run.
    """
    import pandas as pd

    from ..results.report import RunRecord, comparison_tables
    from .results import Result

    if not results and not named:
        raise TypeError("compare: give at least one Result (what run or load returns): compare(vs, as_)")
    items = [(None, r) for r in results] + list(named.items())
    records, seen = [], {}
    for label, r in items:
        if not isinstance(r, Result):
            raise TypeError(f"compare: {label or type(r).__name__}: not a Result (what run or load returns)")
        if label is None:
            seen[r.name] = seen.get(r.name, 0) + 1
            label = r.name if seen[r.name] == 1 else f"{r.name} ({seen[r.name]})"
            if label in named:  # the table would file two runs under one label
                raise ValueError(
                    f"compare: {label}=: a keyword that is also the name of a run given without one "
                    f"(the {r.name} run): give the keyword another label"
                )
        note = "" if r.complete else r.message
        t_end = r.metrics.get("t_end_s") if isinstance(r.metrics, dict) else None
        if r.complete and t_end is not None and abs(t_end - 60.0) > 1e-6:
            note = f"{t_end:g} s run (the paper's are 60 s)"
        metrics = r.metrics if "error" not in r.metrics else {}
        state = "complete" if r.complete else "incomplete"
        records.append(RunRecord(r.folder or Path(label), r.name, label, state, r.metadata, metrics, None, note))
    table, _ = comparison_tables(records)
    columns = {}
    for rec in records:
        rows = table[table.run == rec.label].set_index("metric")
        for part in ("ours", "paper", "ratio"):
            columns[(rec.label, part)] = pd.to_numeric(rows[part], errors="coerce")
    wide = pd.DataFrame(columns)
    wide.columns.names = ["run", ""]
    wide.attrs["notes"] = {rec.label: rec.note for rec in records if rec.note}
    return wide
