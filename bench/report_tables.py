"""Rewrite eval/REPORT.md's tables of the converged study (its run count, "Where it stands" and "Pre-filled
minus empty") from the study's committed leaderboard, so that they never lag its records; the prose
around them is written by hand. `tests/test_report.py` checks the result independently.

    python bench/report_tables.py eval/converged eval/converged.toml eval/REPORT.md
"""

from __future__ import annotations

import argparse
import json
import re
from pathlib import Path

from sbdata.study.spec import read_spec

BASELINES = {"floor (floor)": "floor (searched)", "schedule": "schedule", "random": "random"}
HEADING = re.compile(r"^## The converged buffer-mix study \(interim: \d+ of \d+ runs\)$", re.M)


def signed(x: float, digits: int) -> str:
    """'+1.36', '−1.34': signed, with a minus sign."""
    return f"{x:+.{digits}f}".replace("-", "\N{MINUS SIGN}")


def _ci(half: float | None) -> str:
    """' ± 1.23', or nothing for a single seed."""
    return "" if half is None else f" ± {half:.2f}"


def results_table(board: dict, scenarios: list[str]) -> list[str]:
    """Every entry and baseline of each scenario, cheapest first (dollars a day, gap in % of the floor)."""
    lines = ["| scenario | method | buffer or dataset | seeds | converged | cost $ (mean ± 95% CI) | gap to floor "
             "| score |", "|---|---|---|---|---|---|---|---|"]  # fmt: skip
    for scenario in scenarios:
        entries = [e for e in board["entries"] if e["scenario"] == scenario]
        floor = next(e["deterministic_cost_usd"] for e in entries if e["method"] == "floor (floor)")

        def cost(e: dict) -> float:
            return e["deterministic_cost_usd"] if e["method"] in BASELINES else e["total_cost_usd"]["mean"]

        for e in sorted(entries, key=lambda e: (cost(e), e["method"] not in BASELINES)):
            if e["method"] in BASELINES:
                gap = "" if e["method"] == "floor (floor)" else f"{signed(100 * (cost(e) - floor) / floor, 1)}%"
                lines.append(f"| {scenario} | {BASELINES[e['method']]} | | | | {cost(e):.2f} | {gap} | |")
                continue
            n = len(e["seeds"])
            lines.append(f"| {scenario} | {e['method']} | {e['mix']} | {n} | {e['converged_seeds']}/{n} | "
                         f"{cost(e):.2f}{_ci(e['total_cost_usd']['ci95'])} | "
                         f"{signed(e['gap_to_floor_pct']['mean'], 1)}% | "
                         f"{e['normalised_score']['mean']:.0f} |")  # fmt: skip
    return lines


def bias_table(board: dict, scenarios: list[str]) -> list[str]:
    """Pre-filled minus empty per scenario and mix (dollars a day)."""
    lines = ["| scenario | pre-filled | seeds (pre-filled / empty) | converged seeds | difference $ | 95% CI $ | p | "
             "permutation p | upper bound $: one-sided 95%, Bonferroni | detectable $ | "
             "at the iteration all reached: difference $ [95% CI] |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]  # fmt: skip
    for scenario in scenarios:
        # fewest demonstrations first
        for r in sorted(board["buffer_bias"].get(scenario, []), key=lambda r: int(re.sub(r"\D", "", r["mix"]) or 0)):
            at = r["at_common_iteration"]
            lo, hi = (signed(x, 2) for x in r["ci95_usd"])
            at_lo, at_hi = (signed(x, 2) for x in at["ci95_usd"])
            lines.append(f"| {scenario} | {r['mix']} | {r['n_prefilled']} / {r['n_empty']} | "
                         f"{r['converged'][0]}/{r['n_prefilled']}, {r['converged'][1]}/{r['n_empty']} | "
                         f"{signed(r['difference_usd'], 2)} | [{lo}, {hi}] | {r['p_value']:.2f} | "
                         f"{r['permutation_p']:.2f} | {signed(r['upper95_usd'], 2)} / "
                         f"{signed(r['upper95_bonferroni_usd'], 2)} | {r['min_detectable_usd']:.2f} | "
                         f"{at['iteration']}: {signed(at['difference_usd'], 2)} [{at_lo}, {at_hi}] |")  # fmt: skip
    return lines


def replace_table(text: str, heading: str, lines: list[str]) -> str:
    """`text` with the first table under `heading` replaced by `lines`."""
    rows = text.split("\n")
    at = rows.index(heading)
    start = next(i for i in range(at + 1, len(rows)) if rows[i].startswith("|"))
    end = next(i for i in range(start, len(rows)) if not rows[i].startswith("|"))
    return "\n".join(rows[:start] + lines + rows[end:])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("study", type=Path, help="published study folder (leaderboard.json, records/)")
    parser.add_argument("spec", type=Path, help="the study's spec (its run count and scenario order)")
    parser.add_argument("report", type=Path, help="the report to rewrite in place")
    args = parser.parse_args()
    board = json.loads((args.study / "leaderboard.json").read_text())
    spec = read_spec(args.spec)
    text = args.report.read_text()
    if not HEADING.search(text):
        raise SystemExit(f"{args.report}: no '## The converged buffer-mix study (interim: N of M runs)' heading")
    done, runs = len(list((args.study / "records").glob("*.json"))), len(spec.runs())
    text = HEADING.sub(f"## The converged buffer-mix study (interim: {done} of {runs} runs)", text, count=1)
    text = replace_table(text, "### Where it stands", results_table(board, spec.scenarios))
    text = replace_table(text, "### Pre-filled minus empty", bias_table(board, spec.scenarios))
    tmp = args.report.with_suffix(".md.tmp")
    tmp.write_text(text)
    tmp.replace(args.report)
    print(f"{args.report}: tables of {done} of {runs} runs")


if __name__ == "__main__":
    main()
