"""eval/REPORT.md's tables of the converged study say what its committed leaderboard says, to the printed
digit, so that a record landing and a report not rewritten (or a number typed by hand) fails here."""

from __future__ import annotations

import importlib.util
import json
import re
from pathlib import Path

import pytest

from sbdata.study.spec import read_spec

EVAL = Path(__file__).resolve().parents[1] / "eval"
STUDY = EVAL / "converged"
BASELINES = {"floor (searched)": "floor (floor)", "schedule": "schedule", "random": "random"}


def signed(x: float, digits: int) -> str:
    """The report's signed number: '+1.36', '−1.34' (a minus sign, not a hyphen)."""
    text = f"{x:+.{digits}f}"
    return text.replace("-", "\N{MINUS SIGN}")


def table(text: str, heading: str) -> list[list[str]]:
    """The rows (cells stripped) of the first table under `heading`, without its header and rule."""
    start = text.index(f"\n{heading}\n")
    rows = []
    for line in text[start:].splitlines()[2:]:
        if line.startswith("#"):
            break
        if line.startswith("|"):
            rows.append([cell.strip() for cell in line.strip().strip("|").split("|")])
        elif rows:
            break
    return rows[2:]


@pytest.fixture(scope="module")
def report() -> str:
    return (EVAL / "REPORT.md").read_text()


@pytest.fixture(scope="module")
def board() -> dict:
    return json.loads((STUDY / "leaderboard.json").read_text())


def test_the_report_counts_the_committed_records(report, real_catalogue):
    records = len(list((STUDY / "records").glob("*.json")))
    runs = len(read_spec(EVAL / "converged.toml").runs())
    interim = re.search(r"## The converged buffer-mix study \(interim: (\d+) of (\d+) runs\)", report)
    if interim:
        assert (int(interim[1]), int(interim[2])) == (records, runs)
    else:
        assert records == runs, "the report calls the study finished, but records are missing"


def test_the_reports_results_table_is_the_leaderboards(report, board):
    rows = table(report, "### Where it stands")
    entries = {(e["scenario"], e["method"], e.get("mix", "")): e for e in board["entries"]}
    floors = {e["scenario"]: e["deterministic_cost_usd"] for e in board["entries"] if e["method"] == "floor (floor)"}
    seen = set()
    for scenario, method, mix, seeds, converged, cost, gap, score in rows:
        where = f"REPORT.md, {scenario} {method} {mix}"
        if method in BASELINES:
            value = entries[(scenario, BASELINES[method], "")]["deterministic_cost_usd"]
            assert cost == f"{value:.2f}", where
            if method != "floor (searched)":
                assert gap == f"{signed(100 * (value - floors[scenario]) / floors[scenario], 1)}%", where
            seen.add((scenario, BASELINES[method], ""))
            continue
        e = entries[(scenario, method, mix)]
        total = e["total_cost_usd"]
        assert seeds == str(len(e["seeds"])), where
        assert converged == f"{e['converged_seeds']}/{len(e['seeds'])}", where
        assert cost == f"{total['mean']:.2f}" + ("" if total["ci95"] is None else f" ± {total['ci95']:.2f}"), where
        assert gap == f"{signed(e['gap_to_floor_pct']['mean'], 1)}%", where
        assert score == f"{e['normalised_score']['mean']:.0f}", where
        seen.add((scenario, method, mix))
    assert seen == set(entries), f"entries the report leaves out: {sorted(set(entries) - seen)}"


def interval(ci: list[float] | None) -> str:
    return "" if ci is None else f"[{signed(ci[0], 2)}, {signed(ci[1], 2)}]"


def check_bias_rows(rows: list[list[str]], bias: dict, named: bool) -> None:
    """The report's rows of a bias table against the leaderboard's rows. `named`: an ablation table, keyed
    by (scenario, ablation, mix) and naming the baseline in a cell; else keyed by (scenario, mix)."""
    assert len(rows) == len(bias)
    for row in rows:
        if named:
            scenario, which, baseline, *cells = row
            r = bias[(scenario, *which.split(" "))]
            assert baseline == f"{r['empty']} empty", which
        else:
            scenario, mix, *cells = row
            r = bias[(scenario, mix)]
        where = f"REPORT.md, {scenario} {r['prefilled']} {r['mix']}"
        seeds, converged, diff, ci, p, perm, upper, detectable, common = cells
        assert seeds == f"{r['n_prefilled']} / {r['n_empty']}", where
        assert converged == f"{r['converged'][0]}/{r['n_prefilled']}, {r['converged'][1]}/{r['n_empty']}", where
        assert (diff, ci) == (signed(r["difference_usd"], 2), interval(r["ci95_usd"])), where
        assert p == ("" if r["p_value"] is None else f"{r['p_value']:.2f}"), where
        assert perm == ("" if r.get("permutation_p") is None else f"{r['permutation_p']:.2f}"), where
        if "upper95_usd" in r:
            assert upper == f"{signed(r['upper95_usd'], 2)} / {signed(r['upper95_bonferroni_usd'], 2)}", where
        else:
            assert upper == "", where
        assert detectable == ("" if r["min_detectable_usd"] is None else f"{r['min_detectable_usd']:.2f}"), where
        at = r["at_common_iteration"]
        assert common == f"{at['iteration']}: {signed(at['difference_usd'], 2)} {interval(at['ci95_usd'])}".strip()


def test_the_reports_bias_tables_are_the_leaderboards(report, board):
    for key, heading in (("buffer_bias", "### Pre-filled minus empty"), ("ablation_bias", "### The ablations")):
        named = key == "ablation_bias"
        bias = {
            (s, r["prefilled"], r["mix"]) if named else (s, r["mix"]): r
            for s, group in board.get(key, {}).items()
            for r in group
        }
        if not bias and f"\n{heading}\n" not in report:
            continue
        check_bias_rows(table(report, heading), bias, named)


def test_the_reports_list_of_runs_not_yet_run_is_the_specs_runs_without_a_record(report, real_catalogue):
    """'Not yet run (N of M):' and its bullets ('- method, mix: scenario seeds 0, 1; ...') name exactly the
    spec's runs that have no committed record (none once the study is finished)."""
    done = {p.stem for p in (STUDY / "records").glob("*.json")}
    runs = read_spec(EVAL / "converged.toml").runs()
    expected = {
        (r.method, r.params.get("buffer", r.params.get("dataset", "")), r.scenario, r.seed)
        for r in runs
        if r.run_id not in done
    }
    match = re.search(r"Not yet run \((\d+) of (\d+)\):\n((?:- .*\n)*)", report)
    if not expected:
        assert match is None, "the study is finished, but the report still lists runs not yet run"
        return
    assert match, "runs are missing, and the report has no 'Not yet run (N of M):' list"
    assert (int(match[1]), int(match[2])) == (len(expected), len(runs))
    listed = set()
    for line in match[3].splitlines():
        method, rest = line[2:].split(", ", 1)
        mix, where = rest.split(": ", 1)
        for part in where.split("; "):
            scenario, seeds = re.fullmatch(r"(\S+) seeds? ([\d, ]+)", part).groups()
            listed |= {(method, mix, scenario, int(seed)) for seed in seeds.split(", ")}
    assert listed == expected


def test_report_tables_drops_the_list_once_the_study_is_finished():
    """bench/report_tables.py rewrites 'Not yet run (N of M):' while runs are missing, and removes that
    sentence and its bullets (keeping the paragraph's other text) once none are."""
    path = EVAL.parent / "bench" / "report_tables.py"
    spec = importlib.util.spec_from_file_location("bench_report_tables", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    text = "Every entry has its seeds. Not yet run (2 of 9):\n- cql, floor:1.0: sb1-winter seeds 0, 1\n\n### Next\n"
    assert module.replace_missing(text, ["- cql, floor:1.0: sb1-winter seed 1"], 1, 9) == (
        "Every entry has its seeds. Not yet run (1 of 9):\n- cql, floor:1.0: sb1-winter seed 1\n\n### Next\n"
    )
    assert module.replace_missing(text, [], 0, 9) == "Every entry has its seeds.\n\n### Next\n"
    assert module.replace_missing("Every entry has its seeds.\n", [], 0, 9) == "Every entry has its seeds.\n"
    with pytest.raises(SystemExit, match="no 'Not yet run"):
        module.replace_missing("Every entry has its seeds.\n", ["- cql, floor:1.0: sb1-winter seed 1"], 1, 9)
    for heading in ("## The converged buffer-mix study (interim: 126 of 137 runs)",
                    "## The converged buffer-mix study (137 runs)"):  # fmt: skip
        assert module.HEADING.search(f"intro\n{heading}\ntext"), heading
