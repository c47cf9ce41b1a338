"""Fault suite fixtures: the flight runner and the results table.

Every flight's row (fault, outcome, restarts, gaps, link findings) is appended to
`target/fault-suite/results.jsonl`; at the end of the session `target/fault-suite/table.md`
is the README's table of what this run measured (trials per fault, outcomes).
"""

import json
import sys
from collections import OrderedDict
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))

import faultlib  # noqa: E402

OUT = faultlib.ROOT / "target" / "fault-suite"


def pytest_sessionstart(session):
    OUT.mkdir(parents=True, exist_ok=True)
    (OUT / "results.jsonl").write_text("")


def pytest_sessionfinish(session, exitstatus):
    path = OUT / "results.jsonl"
    if not path.exists():
        return
    rows = [json.loads(ln) for ln in path.read_text().splitlines() if ln.strip()]
    if not rows:
        return
    groups = OrderedDict()
    for r in rows:
        groups.setdefault(r["fault"], []).append(r)
    lines = [
        "| fault | trials | outcomes | expected | longest setpoint gap in control (wire) | wire violations |",
        "|---|---|---|---|---|---|",
    ]
    for fault, rs in groups.items():
        outcomes = OrderedDict()
        for r in rs:
            outcomes[r["outcome"]] = outcomes.get(r["outcome"], 0) + 1
        text = ", ".join(f"{k} {v}" for k, v in outcomes.items())
        gap = max(r["wire_gap_s"] for r in rs)
        lines.append(
            f"| {fault} | {len(rs)} | {text} | {rs[0]['expected']} | {gap:.2f} s | "
            f"{sum(r['violations'] for r in rs)} |"
        )
    total = sum(r["wall_s"] for r in rows)
    lines.append("")
    lines.append(f"{len(rows)} flights, {total:.0f} s of flight wall time.")
    (OUT / "table.md").write_text("\n".join(lines) + "\n")


@pytest.fixture
def record():
    """record(fault, expected, flight, wall_s): one row of the results table."""

    def add(fault, expected, flight, wall_s):
        row = {
            "fault": fault,
            "expected": expected,
            "outcome": flight.outcome,
            "restarts": flight.restarts(),
            "holds": flight.report["sitl"].get("holds"),
            "report_gap_s": flight.report.get("setpoint_gap_max_s"),
            "wire_gap_s": flight.link["setpoint_gap_max_s"],
            "violations": flight.link["n_violations"],
            "events": flight.report["sitl"].get("events"),
            "wall_s": wall_s,
        }
        OUT.mkdir(parents=True, exist_ok=True)
        with open(OUT / "results.jsonl", "a") as f:
            f.write(json.dumps(row) + "\n")

    return add
