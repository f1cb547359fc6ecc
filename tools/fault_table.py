"""Every fault of ``hil.faults``, injected in one run each, and what came of it: the table of
the README's fault section.

    python tools/fault_table.py [--onset 12.75] [--gait-cycles 9] [--json FILE]

Each run is the in-process engine (the real master and the real emulated nodes, lock-step) on
the nominal device, seed 0, level walking; the onset defaults to the fourth assisted stride's
stance with the left cable pulling (100 N), the hardest moment to go safe. Times are in
simulated milliseconds from the fault's effect (``jobs.fault_report``).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from hil.faults import FAULTS
from jobs.fault_report import simulate_fault


def fault_row(fault: str, gait_cycles: int) -> dict:
    run, record = simulate_fault(fault, gait_cycles)
    record["why"] = run.result.fault
    return record


def _ms(record: dict, key: str) -> str:
    value = record.get(key)
    if value is None:
        return "never"
    return f"{1000 * (value - record['effect_at']):.0f}"


def markdown(rows: list[dict]) -> str:
    lines = [
        "| fault | reaction | detected, ms | drives off, ms | safe, ms | peak after, N "
        "| slack window peak, N | met |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        slack = f"{r['slack_peak_n']:.1f}" if "slack_peak_n" in r else ""
        lines.append(
            f"| `{r['name']}` | {r['reaction']} | {_ms(r, 'detected_at')} "
            f"| {_ms(r, 'drives_off_at')} | {_ms(r, 'safe_at')} "
            f"| {r['peak_force_after_n']:.0f} | {slack} | {'yes' if r['met'] else '**no**'} |"
        )
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--onset", type=float, default=12.75)
    parser.add_argument("--gait-cycles", type=int, default=9)
    parser.add_argument("--json", type=Path)
    args = parser.parse_args()
    rows = [fault_row(f"{name}@{args.onset:g}", args.gait_cycles) for name in FAULTS]
    print(markdown(rows))
    if args.json:
        args.json.write_text(json.dumps(rows, indent=1) + "\n")


if __name__ == "__main__":
    main()
