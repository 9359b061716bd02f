"""Compare two copies of the committed results: which figures changed, and which changes are measurements.

Run after regenerating the results with other library versions (docs/install.md), e.g. in a second checkout:

    python experiments/compare_results.py OLD_CHECKOUT/experiments NEW_CHECKOUT/experiments [--json FILE]

For every summary.md under both folders it pairs the rows of the per-level table (controller, level) and
counts the rows whose cells changed, and names those the summary flags neither mixed nor chaotic (there a
trial is a measurement, and a change is not round-off amplified by a bifurcating loop); a success rate or
median IE whose 95% intervals no longer overlap is a change the project would claim (docs/robustness.md: a
difference only where intervals separate). For every margins.md it pairs the cells (key, controller,
direction) and lists those whose margin moved by more than the search's resolution. Prints a markdown
report; ``--json`` writes the same as data.
"""

from __future__ import annotations

import argparse
import json
import re
import sys
from pathlib import Path
from typing import Any

_INTERVAL = re.compile(r"\[\s*([-+0-9.e]+),\s*([-+0-9.e]+)\s*\]")
_MARGIN = re.compile(r"^(> range|fails at nominal|n/a|[-+0-9.e]+)")


def _tables(text: str) -> list[list[dict[str, str]]]:
    """Every markdown table of a page, as rows keyed by the header's cells."""
    tables: list[list[dict[str, str]]] = []
    lines = text.splitlines()
    i = 0
    while i < len(lines) - 1:
        if lines[i].startswith("|") and re.match(r"^\|[-|: ]+\|$", lines[i + 1]):
            header = [c.strip() for c in lines[i].strip("|").split("|")]
            rows = []
            i += 2
            while i < len(lines) and lines[i].startswith("|"):
                cells = [c.strip() for c in lines[i].strip("|").split("|")]
                rows.append(dict(zip(header, cells, strict=False)))
                i += 1
            tables.append(rows)
        else:
            i += 1
    return tables


def _interval(cell: str) -> tuple[float, float] | None:
    match = _INTERVAL.search(cell)
    return (float(match[1]), float(match[2])) if match else None


def _separate(a: tuple[float, float] | None, b: tuple[float, float] | None) -> bool:
    return a is not None and b is not None and (a[1] < b[0] or b[1] < a[0])


def compare_summary(old: str, new: str) -> dict[str, Any]:
    """The per-level rows of two summary.md texts: how many changed, and which changes are measurements."""

    def rows(text: str) -> dict[tuple[str, str], dict[str, str]]:
        for table in _tables(text):
            if table and "success 95% CI" in table[0]:
                level = next(k for k in table[0] if k not in ("controller",))
                return {(r["controller"], r[level]): r for r in table}
        return {}

    a, b = rows(old), rows(new)
    changed, success_moved, separated, steady = [], [], [], []
    for key in sorted(set(a) & set(b)):
        if a[key] != b[key]:
            changed.append(key)
            if not (a[key].get("spread") or b[key].get("spread")):
                steady.append(key)
        if a[key].get("success") != b[key].get("success"):
            success_moved.append((key, a[key]["success"], b[key]["success"]))
        for column in ("success 95% CI", "IE 95% CI"):
            if _separate(_interval(a[key].get(column, "")), _interval(b[key].get(column, ""))):
                separated.append((key, column, a[key][column], b[key][column]))
    return {
        "rows": len(set(a) & set(b)),
        "unpaired": len(set(a) ^ set(b)),
        "changed": len(changed),
        "changed_steady": [list(k) for k in steady],
        "success_moved": success_moved,
        "separated": separated,
    }


def compare_margins(old: str, new: str) -> dict[str, Any]:
    """The margin cells of two margins.md texts that moved by more than the search's resolution."""

    def cells(text: str) -> dict[tuple[str, str, str], tuple[str, float]]:
        out: dict[tuple[str, str, str], tuple[str, float]] = {}
        for table in _tables(text):
            for r in table:
                if "resolution" not in r:
                    continue
                for side in ("below nominal", "above nominal"):
                    match = _MARGIN.match(r.get(side, ""))
                    value = match[1] if match else r.get(side, "")
                    out[(r["key"], r["controller"], side)] = (value, float(r["resolution"]))
        return out

    a, b = cells(old), cells(new)
    moved = []
    for key in sorted(set(a) & set(b)):
        (va, res), (vb, _) = a[key], b[key]
        try:
            differs = abs(float(va) - float(vb)) > res
        except ValueError:
            differs = va != vb
        if differs:
            moved.append((key, va, vb))
    return {"cells": len(set(a) & set(b)), "moved": moved}


def compare(old_root: Path, new_root: Path) -> dict[str, Any]:
    """Every summary.md and margins.md present under both folders, compared."""
    report: dict[str, Any] = {"summaries": {}, "margins": {}}
    for path in sorted(old_root.rglob("summary.md")):
        other = new_root / path.relative_to(old_root)
        if other.is_file():
            report["summaries"][str(path.relative_to(old_root))] = compare_summary(path.read_text(), other.read_text())
    for path in sorted(old_root.rglob("margins.md")):
        other = new_root / path.relative_to(old_root)
        if other.is_file():
            report["margins"][str(path.relative_to(old_root))] = compare_margins(path.read_text(), other.read_text())
    return report


def render(report: dict[str, Any]) -> str:
    """The report as markdown: a row per summary and per margins page."""
    lines = [
        "| summary | rows | rows changed | of them not flagged mixed or chaotic | success changed "
        "| intervals separated |",
        "|---|---|---|---|---|---|",
    ]
    for name, s in report["summaries"].items():
        moved = "; ".join(f"{c} {lvl}: {x} -> {y}" for (c, lvl), x, y in s["success_moved"]) or "none"
        sep = "; ".join(f"{c} {lvl} {col}: {x} -> {y}" for (c, lvl), col, x, y in s["separated"]) or "none"
        steady = "; ".join(f"{c} {lvl}" for c, lvl in s["changed_steady"]) or "none"
        lines.append(f"| {name} | {s['rows']} | {s['changed']} | {steady} | {moved} | {sep} |")
    lines += ["", "| margins | cells | moved by more than the resolution |", "|---|---|---|"]
    for name, m in report["margins"].items():
        moved = "; ".join(f"{c} {side}: {x} -> {y}" for (_, c, side), x, y in m["moved"]) or "none"
        lines.append(f"| {name} | {m['cells']} | {moved} |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("old", type=Path, help="a results folder (e.g. a checkout's experiments/)")
    parser.add_argument("new", type=Path, help="the same folder regenerated")
    parser.add_argument("--json", type=Path, help="also write the comparison as JSON")
    args = parser.parse_args(argv)
    for folder in (args.old, args.new):
        if not folder.is_dir():
            print(f"error: {folder}: not a folder", file=sys.stderr)
            return 2
    report = compare(args.old, args.new)
    sys.stdout.write(render(report))
    if args.json:
        args.json.write_text(json.dumps(report, indent=1, default=list) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
