"""docs/fault_table.md, the fault table of REFERENCES.md section 8 (issue 15), is checked against the tests:
every row A1-A15, B1-B9, C1-C7, D1, D2 appears exactly once with a status among covered, partial, absent,
n/a; every test it names exists (the file, and a ``def`` of that name in it); a row that claims any
coverage names at least one test; the summary's counts are the rows' counts. The checker is shown to
fail on doctored tables."""

from __future__ import annotations

import re
from collections import Counter
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
TABLE = ROOT / "docs" / "fault_table.md"
ROWS = ([f"A{i}" for i in range(1, 16)] + [f"B{i}" for i in range(1, 10)] + [f"C{i}" for i in range(1, 8)]
        + ["D1", "D2"])
STATUSES = ("covered", "partial", "absent", "n/a")
#: a test named in the table: `tests/file.py::function` or `benchmarks/file.py::function`, a parametrised
#: case in brackets
TEST_REF = re.compile(r"^((?:tests|benchmarks)/[\w./-]+\.py)::(\w+)(\[[^\]`]*\])?$")
COUNTS = re.compile(r"\*\*Counts:\*\* covered (\d+), partial (\d+), absent (\d+), n/a (\d+) \((\d+) rows\)")


def _cells(line: str) -> list[str]:
    """The cells of a Markdown table line (``\\|`` is a pipe inside a cell)."""
    return [c.strip() for c in re.split(r"(?<!\\)\|", line.strip())[1:-1]]


def parse_table(text: str) -> list[dict]:
    """Every row of every table whose header has the columns ``#``, ``Status`` and ``Tests``:
    ``{"id", "status", "tests": [backticked items of the Tests cell], "line"}``."""
    lines = text.splitlines()
    rows = []
    i = 0
    while i < len(lines):
        head = _cells(lines[i]) if lines[i].lstrip().startswith("|") else []
        if head and {"#", "Status", "Tests"} <= set(head) and i + 1 < len(lines) and set(lines[i + 1].strip()) <= set("|-: "):
            c_id, c_st, c_te = head.index("#"), head.index("Status"), head.index("Tests")
            i += 2
            while i < len(lines) and lines[i].lstrip().startswith("|"):
                cells = _cells(lines[i])
                if len(cells) != len(head):
                    rows.append({"id": cells[0] if cells else "?", "status": None, "tests": [], "line": i + 1,
                                 "error": f"{len(cells)} cells, the header has {len(head)}"})
                else:
                    rows.append({"id": cells[c_id], "status": cells[c_st], "tests": re.findall(r"`([^`]*)`", cells[c_te]),
                                 "line": i + 1})
                i += 1
            continue
        i += 1
    return rows


def check_table(text: str, root: Path = ROOT) -> list[str]:
    """What is wrong with a fault table (empty: nothing)."""
    problems = []
    rows = parse_table(text)
    seen = Counter(r["id"] for r in rows)
    for rid in ROWS:
        if seen[rid] != 1:
            problems.append(f"row {rid} appears {seen[rid]} times (must be once)")
    for rid in sorted(set(seen) - set(ROWS)):
        problems.append(f"row {rid!r} is not an item of REFERENCES.md section 8")
    sources: dict[Path, str] = {}
    for r in rows:
        where = f"row {r['id']} (line {r['line']})"
        if r.get("error"):
            problems.append(f"{where}: {r['error']}")
            continue
        if r["status"] not in STATUSES:
            problems.append(f"{where}: status {r['status']!r} is not one of {', '.join(STATUSES)}")
        if r["status"] in ("covered", "partial") and not r["tests"]:
            problems.append(f"{where}: {r['status']} but names no test")
        for ref in r["tests"]:
            m = TEST_REF.match(ref)
            if not m:
                problems.append(f"{where}: {ref!r} is not a test reference (tests/FILE.py::NAME)")
                continue
            path = root / m.group(1)
            if path not in sources:
                sources[path] = path.read_text(encoding="utf-8") if path.is_file() else ""
            if not path.is_file():
                problems.append(f"{where}: {m.group(1)} does not exist")
            elif not re.search(rf"^\s*(?:async\s+)?def {re.escape(m.group(2))}\(|^{re.escape(m.group(2))} = \w+\.TestCase$",
                               sources[path], re.M):  # a def, or a hypothesis state machine's TestCase
                problems.append(f"{where}: {m.group(1)} has no def {m.group(2)}")
    c = COUNTS.search(text)
    if c is None:
        problems.append("no summary line '**Counts:** covered N, partial N, absent N, n/a N (N rows)'")
    else:
        told = dict(zip((*STATUSES, "rows"), map(int, c.groups())))
        have = Counter(r["status"] for r in rows)
        real = {s: have[s] for s in STATUSES} | {"rows": len(rows)}
        if told != real:
            problems.append(f"summary counts {told} differ from the rows' {real}")
    return problems


def test_the_fault_table_is_whole_and_names_only_existing_tests():
    text = TABLE.read_text(encoding="utf-8")
    assert check_table(text) == []
    rows = parse_table(text)
    assert [r["id"] for r in rows] == ROWS  # in the order of REFERENCES.md
    assert sum(len(r["tests"]) for r in rows) > 100


def _row_line(text: str, rid: str) -> str:
    return next(ln for ln in text.splitlines() if ln.startswith(f"| {rid} |"))


@pytest.mark.parametrize("doctor, expect", [
    (lambda t: t.replace(_row_line(t, "A7") + "\n", ""), "row A7 appears 0 times"),
    (lambda t: t.replace(_row_line(t, "C3"), _row_line(t, "C3") + "\n" + _row_line(t, "C3")), "row C3 appears 2 times"),
    (lambda t: t.replace("`tests/test_supervisor.py::test_ramp_step_limits_and_lands`",
                         "`tests/test_supervisor.py::test_ramp_step_that_never_was`", 1),
     "tests/test_supervisor.py has no def test_ramp_step_that_never_was"),
    (lambda t: t.replace("`tests/test_eventlog.py::test_append_read_and_continue`",
                         "`tests/test_no_such_file.py::test_append_read_and_continue`"),
     "tests/test_no_such_file.py does not exist"),
    (lambda t: t.replace("`tests/test_runtime.py::test_wall_clock_jump_changes_nothing`",
                         "`tests/test_runtime.py:test_wall_clock_jump_changes_nothing`"), "is not a test reference"),
    (lambda t: t.replace(_row_line(t, "B2"), _row_line(t, "B2").replace("| covered |", "| mostly |", 1)),
     "status 'mostly' is not one of"),
    (lambda t: t.replace("| D2 |", "| D3 |", 1), "row 'D3' is not an item"),
    (lambda t: t.replace("**Counts:** covered ", "**Counts:** covered 1"), "summary counts"),
    (lambda t: t.replace(_row_line(t, "A6"), _row_line(t, "A6").replace(" | partial |", " | partial | extra |", 1)),
     "cells, the header has"),
])
def test_the_check_fails_on_a_doctored_table(doctor, expect):
    good = TABLE.read_text(encoding="utf-8")
    bad = doctor(good)
    assert bad != good
    problems = check_table(bad)
    assert any(expect in p for p in problems), problems
