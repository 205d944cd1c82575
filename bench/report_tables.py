"""Rewrite eval/REPORT.md's tables of the converged study (its run count, "Where it stands" and its list of
runs not yet run, "Pre-filled minus empty" and, once there are ablation rows, "The ablations") from the
study's committed leaderboard, so that they never lag its records; the prose around them is written by hand.
`tests/test_report.py` checks the result independently.

    python bench/report_tables.py eval/converged eval/converged.toml eval/REPORT.md
"""

from __future__ import annotations

import argparse
import json
import re
from pathlib import Path

from sbdata.study.spec import read_spec

BASELINES = {"floor (floor)": "floor (searched)", "schedule": "schedule", "random": "random"}
HEADING = re.compile(r"^## The converged buffer-mix study \((?:interim: \d+ of )?\d+ runs\)$", re.M)
MISSING = re.compile(r" ?Not yet run \(\d+ of \d+\):")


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


def bias_table(board: dict, scenarios: list[str], key: str = "buffer_bias") -> list[str]:
    """Pre-filled minus empty per scenario and mix (dollars a day): the leaderboard's `buffer_bias` rows, or
    its `ablation_bias` rows (then with the ablation and its baseline named)."""
    ablations = key == "ablation_bias"
    named = "| ablation | empty-buffer baseline " if ablations else "| pre-filled "
    lines = [f"| scenario {named}| seeds (pre-filled / empty) | converged seeds | difference $ | 95% CI $ | p | "
             "permutation p | upper bound $: one-sided 95%, Bonferroni | detectable $ | "
             "at the iteration all reached: difference $ [95% CI] |",
             "|---|---|---|---|---|---|---|---|---|---|---|" + ("---|" if ablations else "")]  # fmt: skip
    for scenario in scenarios:
        # fewest demonstrations first
        for r in sorted(board.get(key, {}).get(scenario, []), key=lambda r: (r["prefilled"], _count(r["mix"]))):
            at = r["at_common_iteration"]
            at_text = f"{at['iteration']}: {signed(at['difference_usd'], 2)} {_interval(at['ci95_usd'])}".rstrip()
            which = f"{r['prefilled']} {r['mix']} | {r['empty']} empty" if ablations else r["mix"]
            lines.append(f"| {scenario} | {which} | {r['n_prefilled']} / {r['n_empty']} | "
                         f"{r['converged'][0]}/{r['n_prefilled']}, {r['converged'][1]}/{r['n_empty']} | "
                         f"{signed(r['difference_usd'], 2)} | {_interval(r['ci95_usd'])} | {_p(r['p_value'])} | "
                         f"{_p(r.get('permutation_p'))} | {_upper(r)} | {_number(r['min_detectable_usd'])} | "
                         f"{at_text} |")  # fmt: skip
    return lines


def _interval(ci: list[float] | None) -> str:
    """'[−4.34, +7.07]', or nothing where the seeds give no interval (one run a side, or no spread)."""
    return "" if ci is None else f"[{signed(ci[0], 2)}, {signed(ci[1], 2)}]"


def _p(p: float | None) -> str:
    return "" if p is None else f"{p:.2f}"


def _number(x: float | None) -> str:
    return "" if x is None else f"{x:.2f}"


def _upper(row: dict) -> str:
    """'+5.96 / +8.83': the one-sided 95% upper bound, plain and Bonferroni-adjusted (nothing without them)."""
    if "upper95_usd" not in row:
        return ""
    return f"{signed(row['upper95_usd'], 2)} / {signed(row['upper95_bonferroni_usd'], 2)}"


def _count(mix: str) -> int:
    """The number of demonstrations a mix names ('schedule:1440' -> 1440)."""
    return int(re.sub(r"\D", "", mix) or 0)


def missing_lines(missing: list) -> list[str]:
    """Runs without a record (`RunSpec`s, in the spec's order), a bullet per method and buffer or dataset:
    '- sac-kept-demonstrations, schedule:14400: sb1-winter seed 2; sb1-shoulder seeds 0, 1, 2'."""
    groups: dict[tuple[str, str], dict[str, list[int]]] = {}
    for run in missing:
        mix = run.params.get("buffer", run.params.get("dataset", ""))
        groups.setdefault((run.method, mix), {}).setdefault(run.scenario, []).append(run.seed)
    lines = []
    for (method, mix), scenarios in groups.items():
        where = "; ".join(
            f"{scenario} seed{'s' if len(seeds) > 1 else ''} {', '.join(map(str, seeds))}"
            for scenario, seeds in scenarios.items()
        )
        lines.append(f"- {method}, {mix}: {where}")
    return lines


def replace_missing(text: str, lines: list[str], missing: int, runs: int) -> str:
    """`text` with ' Not yet run (N of M):' counting `missing` of `runs` and its bullets replaced by `lines`;
    with none missing, the sentence and its bullets removed."""
    match = MISSING.search(text)
    if match is None:
        if not missing:
            return text
        raise SystemExit("the report has no 'Not yet run (N of M):' list")
    rest = text[match.end() :].split("\n")
    end = next(i for i in range(1, len(rest)) if not rest[i].startswith("- "))
    if not missing:
        return text[: match.start()] + "\n".join([""] + rest[end:])
    return text[: match.start()] + f" Not yet run ({missing} of {runs}):" + "\n".join([""] + lines + rest[end:])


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
        raise SystemExit(f"{args.report}: no '## The converged buffer-mix study ([interim: N of ]M runs)' heading")
    done_ids = {p.stem for p in (args.study / "records").glob("*.json")}
    all_runs = spec.runs()
    done, runs = len(done_ids), len(all_runs)
    progress = f"interim: {done} of {runs} runs" if done < runs else f"{runs} runs"
    text = HEADING.sub(f"## The converged buffer-mix study ({progress})", text, count=1)
    text = replace_table(text, "### Where it stands", results_table(board, spec.scenarios))
    missing = [r for r in all_runs if r.run_id not in done_ids]
    text = replace_missing(text, missing_lines(missing), len(missing), runs)
    text = replace_table(text, "### Pre-filled minus empty", bias_table(board, spec.scenarios))
    if any(board.get("ablation_bias", {}).values()):
        if "\n### The ablations\n" not in text:
            raise SystemExit(f"{args.report}: the leaderboard has ablation rows and the report no '### The ablations'")
        text = replace_table(text, "### The ablations", bias_table(board, spec.scenarios, "ablation_bias"))
    tmp = args.report.with_suffix(".md.tmp")
    tmp.write_text(text)
    tmp.replace(args.report)
    print(f"{args.report}: tables of {done} of {runs} runs")


if __name__ == "__main__":
    main()
