"""Receivers compared: the seed's Table 2 of each receiver side by side, with its verdict and
what its integrity rests on (the offline page ``receivers.html`` and ``receivers.md``).

Pure formatting of what the route and integrity stages of each receiver already hold; it
re-evaluates nothing.
"""

from __future__ import annotations

import html
from dataclasses import dataclass
from pathlib import Path

from stages.mhss import fault_kinds_text, per_system_text
from stages.report import TABLE_COLUMNS, markdown_table


@dataclass
class ReceiverRun:
    """One receiver's run of a scenario: ``label`` ("GPS L1 + LTE (the seed)"), ``rows`` its
    Table 2 (:func:`stages.report.table_rows`), ``verdict``, ``integrity`` the integrity
    stage's summary (HPL median/p95, faulty share, per-constellation counts, fault
    attribution, seconds), ``report`` the relative link to its full report."""

    label: str
    rows: list[dict]
    verdict: str
    integrity: dict
    report: str


def _metres(x) -> str:
    return "—" if x is None else f"{x:.1f} m"


def integrity_lines(s: dict) -> list[str]:
    """The integrity figures of one receiver, one line each."""
    per = per_system_text(s.get("per_system_median", {}))
    rests = fault_kinds_text(s.get("fault_attribution", {}))
    return [f"HPL median {_metres(s.get('hpl_median_m'))}, p95 {_metres(s.get('hpl_p95_m'))}; "
            f"available {s['available_fraction']:.1%}, faulty {s['fault_fraction']:.1%}",
            f"measurements per node-epoch (median): {s.get('median_n_gnss', 0):g} GNSS + "
            f"{s.get('median_n_lte', 0):g} LTE",
            f"per constellation, median LOS / NLOS tracked / NLOS dropped: {per}",
            f"faulty node-epochs' detections rest on: {rests}",
            f"integrity stage {s.get('seconds', 0):.1f} s "
            f"({s.get('node_epochs_per_s', 0):,} node-epochs/s)"]


def write_comparison(title: str, runs: list[ReceiverRun], md_path: Path,
                     html_path: Path) -> str:
    """Write ``receivers.md`` and the self-contained ``receivers.html``; returns the markdown.

    Parameters
    ----------
    title : str
        Page title (the scenario).
    runs : list of ReceiverRun
        The receivers, in the order shown.
    md_path, html_path : Path
        Files to write.
    """
    md = [f"# {title}: receivers compared", ""]
    for r in runs:
        md += [f"## {r.label}", "", f"**{r.verdict}**", "", markdown_table(r.rows), "",
               *(f"- {ln}" for ln in integrity_lines(r.integrity)), "",
               f"Full report: {r.report}", ""]
    text = "\n".join(md)
    md_path.write_text(text)
    cols = []
    for r in runs:
        head = "".join(f"<th>{html.escape(c)}</th>" for c in TABLE_COLUMNS)
        body = "".join("<tr>" + "".join(f"<td>{html.escape(str(row[c]))}</td>"
                                        for c in TABLE_COLUMNS) + "</tr>" for row in r.rows)
        facts = "".join(f"<li>{html.escape(ln)}</li>" for ln in integrity_lines(r.integrity))
        cols.append(f'<section><h2>{html.escape(r.label)}</h2>'
                    f'<p class="verdict">{html.escape(r.verdict)}</p>'
                    f"<table><tr>{head}</tr>{body}</table><ul>{facts}</ul>"
                    f'<p><a href="{html.escape(r.report)}">full report</a></p></section>')
    html_path.write_text(
        "<!doctype html><html><head><meta charset='utf-8'>"
        f"<title>{html.escape(title)}: receivers compared</title><style>"
        "body{font-family:sans-serif;margin:1.5em}main{display:flex;gap:2em;flex-wrap:wrap}"
        "section{flex:1 1 40em}table{border-collapse:collapse;font-size:0.9em}"
        "td,th{border:1px solid #bbb;padding:0.25em 0.5em}.verdict{font-weight:bold}"
        f"</style></head><body><h1>{html.escape(title)}: receivers compared</h1>"
        f"<main>{''.join(cols)}</main></body></html>")
    return text
