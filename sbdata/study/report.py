"""`sbdata study report DIR`: records -> leaderboard.json (schema-checked), a Markdown table, figures.

Records of one method, scenario and grid point are merged over seeds: mean and 95% t-interval of
the converged cost (and its electricity/gas split), CO2, comfort, gap to the floor and normalised
score (0 = schedule, 100 = floor). A record that fails `eval/record.schema.json` is reported and
left out, never merged.
"""

from __future__ import annotations

import json
from collections import defaultdict
from pathlib import Path

import jsonschema
import numpy as np

from sbdata.intervals import interval
from sbdata.jsonfiles import read_json, write_json, write_text_atomic
from sbdata.references import normalised_score

SCHEMA_DIR = Path(__file__).resolve().parents[2] / "eval"
METRICS = (
    "total_cost_usd",
    "electricity_cost_usd",
    "gas_cost_usd",
    "co2_kg",
    "comfort_violation_pct",
    "gap_to_floor_usd",
    "gap_to_floor_pct",
    "normalised_score",
)


def _schema(name: str) -> dict:
    return json.loads((SCHEMA_DIR / name).read_text())


def load_records(results: Path, extra: list[Path] = ()) -> tuple[list[dict], list[str]]:
    """Valid records of `results/records` and of the `extra` record files, and one line per rejected file."""
    schema = _schema("record.schema.json")
    good, rejected = [], []
    paths = sorted((results / "records").glob("*.json")) + [Path(p) for p in extra]
    for path in paths:
        if path.name.endswith(".failed.json"):
            rejected.append(f"{path.name}: the run failed ({read_json(path, 'failed run record').get('error', '?')})")
            continue
        try:
            record = read_json(path, "run record")
            jsonschema.validate(record, schema)
        except (ValueError, jsonschema.ValidationError) as exc:
            rejected.append(f"{path.name}: {getattr(exc, 'message', exc)}")
            continue
        good.append(record)
    return good, rejected


REWARD_COLOURS = {"default": "tab:blue", "weights": "tab:orange", "time-adaptive": "tab:green"}


def reward_scheme(entry: dict) -> str:
    """'time-adaptive' (unoccupied weights set), 'weights' (other fixed weights) or 'default'."""
    if entry["params"].get("reward_weights_unoccupied") is not None:
        return "time-adaptive"
    return "weights" if entry["params"].get("reward_weights") is not None else "default"


def _score(record: dict, cost: float) -> float | None:
    """The normalised score of `cost` against the record's references (0 random, 100 floor); None for
    records that carry no random reference (sbdata 0.1 records, whose score was anchored on the schedule)."""
    s = record["summary"]
    if "random_usd" not in s:
        return None
    return normalised_score(cost, s["floor_usd"], s["random_usd"])


def _is_converged(record: dict) -> bool:
    return bool(record["summary"].get("convergence", {}).get("converged", False))


def merge(records: list[dict]) -> list[dict]:
    """One leaderboard entry per (method, scenario, grid point), plus the measured baselines."""
    groups: dict[str, list[dict]] = defaultdict(list)
    for r in records:
        run = r["run"]
        key = json.dumps(
            [r.get("kind", "study"), run["method"], run["scenario"], run["algorithm"], run["params"], run["env"]],
            sort_keys=True,
        )
        groups[key].append(r)
    entries, baselines = [], {}
    for rs in groups.values():
        run = rs[0]["run"]
        conv = [r["summary"]["converged"] for r in rs]
        s0 = rs[0]["summary"]
        entry = {
            "kind": rs[0].get("kind", "study"),
            "method": run["method"],
            "scenario": run["scenario"],
            "algorithm": run["algorithm"],
            "params": run["params"],
            "env": run["env"],
            "mix": run["params"].get("buffer", run["params"].get("dataset")),
            "effective_gamma": rs[0].get("effective_gamma"),
            "seeds": sorted(r["run"]["seed"] for r in rs),
            "budget": run["budget"],
            "converged_last_k": conv[0].get("last_k"),
            "converged_seeds": sum(_is_converged(r) for r in rs),
            **{m: interval([c[m] for c in conv]) for m in METRICS if m != "normalised_score"},
            "normalised_score": interval([_score(r, r["summary"]["converged"]["total_cost_usd"]) for r in rs]),
            "best_total_cost_usd": min(r["summary"]["best"]["total_cost_usd"] for r in rs),
            "last_total_cost_usd": interval([r["summary"]["last"]["total_cost_usd"] for r in rs]),
            "floor_usd": s0["floor_usd"],
            "schedule_usd": s0["schedule_usd"],
            "random_usd": s0.get("random_usd"),
            "datasets": {k: v for r in rs for k, v in r.get("datasets", {}).items()},
            "sbdata_version": rs[0]["sbdata_version"],
        }
        if entry["kind"] == "evaluation":
            entry["policy"] = rs[0]["policy"]
            entry["held_out_total_cost_usd"] = rs[0]["summary"]["held_out"]["total_cost_usd"]
            entry["converged_seeds"] = None  # an evaluated agent is not trained here
        entries.append(entry)
        if "water_bounds_k" not in run["params"]:  # the floor of the scenario's own action space
            baselines[run["scenario"]] = (s0["floor_usd"], s0["schedule_usd"], s0.get("random_usd"))
    for rs in groups.values():
        s0 = rs[0]["summary"]
        baselines.setdefault(rs[0]["run"]["scenario"], (s0["floor_usd"], s0["schedule_usd"], s0.get("random_usd")))
    for scenario, (floor, sched, random) in sorted(baselines.items()):
        rows = (("schedule", sched), ("min-action (floor)", floor), ("random", random))
        for name, cost in rows:
            if cost is not None:
                entries.append(
                    {"method": name, "scenario": scenario, "algorithm": "rule", "deterministic_cost_usd": cost}
                )
    return sorted(
        entries, key=lambda e: (e["scenario"], e.get("total_cost_usd", {}).get("mean", e.get("deterministic_cost_usd")))
    )


def _cell(interval: dict | None, fmt: str) -> str:
    return "" if interval is None else fmt.format(interval["mean"])


def markdown(entries: list[dict], gaps: dict[str, list[dict]]) -> str:
    lines = [
        "| scenario | method | mix | budget | γ_eff | seeds | converged | cost $ (mean ± 95% CI) | held-out $ "
        "| electricity $ | gas $ | CO2 kg | comfort % | gap to floor | score |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for e in entries:
        if "deterministic_cost_usd" in e:
            cost = e["deterministic_cost_usd"]
            lines.append(f"| {e['scenario']} | {e['method']} | | | | | | {cost:.2f} | | | | | | | |")
            continue
        ci = e["total_cost_usd"]["ci95"]
        cost = f"{e['total_cost_usd']['mean']:.2f}" + (f" ± {ci:.2f}" if ci is not None else "")
        held = e.get("held_out_total_cost_usd")
        held_text = "" if held is None else f"{held['mean']:.2f}" + (f" ± {held['ci95']:.2f}" if held["ci95"] else "")
        conv = "" if e["converged_seeds"] is None else f"{e['converged_seeds']}/{len(e['seeds'])}"
        gamma = "" if e["effective_gamma"] is None else f"{e['effective_gamma']:.3f}"
        lines.append(
            f"| {e['scenario']} | {e['method']} | {e['mix'] or ''} | {budget_label(e)} | {gamma} | "
            f"{len(e['seeds'])} | {conv} | {cost} | {held_text} | "
            f"{e['electricity_cost_usd']['mean']:.2f} | {e['gas_cost_usd']['mean']:.3f} | {e['co2_kg']['mean']:.2f} | "
            f"{e['comfort_violation_pct']['mean']:.1f} | {e['gap_to_floor_pct']['mean']:+.2f}% | "
            f"{_cell(e['normalised_score'], '{:.0f}')} |"
        )
    lines += [
        "",
        "converged: seeds whose last evaluations met the convergence criterion (`sbdata.train.common.convergence`). "
        "score: 100 x (random - cost) / (random - floor), D4RL's convention on daily cost (0 = random actions, "
        "100 = the floor); empty for records without a random reference.",
    ]
    for scenario, rows in gaps.items():
        lines += ["", f"Gap decomposition, {scenario} (the paper's Table 2):", "", "| component | cost $ | % of gap |"]
        lines.append("|---|---|---|")
        for row in rows:
            share = "" if row["share_of_gap_pct"] is None else f"{row['share_of_gap_pct']:.0f}%"
            cost = f"{row['cost_usd']:+.2f}" if row.get("difference") else f"{row['cost_usd']:.2f}"
            lines.append(f"| {row['component']} | {cost} | {share} |")
    return "\n".join(lines)


def budget_label(entry: dict) -> str:
    if entry.get("kind") == "evaluation":
        return "evaluated"
    b = entry["budget"]
    return f"{b['iterations']} it" if entry["algorithm"] == "sac" else f"{b['offline_updates']} upd"


def _is_plain_sac(entry: dict) -> bool:
    """SAC with no ablation axis set: only a buffer, the coupled discount and the scenario's bounds."""
    p = entry["params"]
    return (
        entry.get("kind", "study") == "study"
        and entry.get("algorithm") == "sac"
        and set(p) <= {"buffer", "env_discount"}
        and p.get("env_discount", "coupled") == "coupled"
    )


def gap_decomposition(entries: list[dict]) -> dict[str, list[dict]]:
    """Table 2 per scenario: schedule -> SAC pre-filled with schedule -> SAC empty -> floor.

    Uses plain SAC (no ablation axis) at the largest budget that has both a schedule-only
    pre-filled buffer (schedule:1440 preferred) and an empty one; scenarios without both are left out.
    The two difference rows hold the difference their label names (pre-filled - empty, empty - floor),
    flagged `difference`; the others are cost levels.
    """
    out = {}
    for scenario in sorted({e["scenario"] for e in entries}):
        plain = [e for e in entries if e["scenario"] == scenario and "total_cost_usd" in e and _is_plain_sac(e)]
        for iterations in sorted({e["budget"]["iterations"] for e in plain}, reverse=True):
            at = [e for e in plain if e["budget"]["iterations"] == iterations]
            empty = [e for e in at if schedule_fraction(e["mix"]) == 0.0]
            filled = sorted(
                (e for e in at if schedule_fraction(e["mix"]) == 1.0), key=lambda e: e["mix"] != "schedule:1440"
            )
            if not (empty and filled):
                continue
            e0, f0 = empty[0], filled[0]
            floor, sched = f0["floor_usd"], f0["schedule_usd"]
            pre, emp = f0["total_cost_usd"]["mean"], e0["total_cost_usd"]["mean"]
            gap = pre - floor

            def share(x: float, gap: float = gap) -> float | None:
                return 100.0 * x / gap if gap > 0 else None

            def level(component: str, cost: float) -> dict:
                return {"component": component, "cost_usd": cost, "share_of_gap_pct": None, "difference": False}

            out[scenario] = [
                level("schedule baseline", sched),
                level(f"SAC pre-filled ({f0['mix']}, {iterations} it)", pre),
                {
                    "component": "buffer bias (pre-filled - empty)",
                    "cost_usd": pre - emp,
                    "share_of_gap_pct": share(pre - emp),
                    "difference": True,
                },
                level(f"SAC empty buffer ({iterations} it)", emp),
                {
                    "component": "residual (empty - floor)",
                    "cost_usd": emp - floor,
                    "share_of_gap_pct": share(emp - floor),
                    "difference": True,
                },
                level("energy floor", floor),
            ]
            break
    return out


def schedule_fraction(mix: str | None) -> float | None:
    """Share of `schedule` transitions in a count mix (None for fractions or no mix)."""
    if not mix or mix in ("empty", "none"):
        return 0.0 if mix else None
    counts = {}
    for part in mix.split(","):
        name, _, amount = part.partition(":")
        if "." in amount:
            return float(amount) if name.strip().endswith("schedule") else None
        counts[name.strip()] = int(amount)
    total = sum(counts.values())
    return (
        sum(v for k, v in counts.items() if k.rsplit("/", 1)[-1].split("-v")[0] == "schedule") / total if total else 0.0
    )


def _save(fig, path: Path) -> Path:
    import matplotlib.pyplot as plt

    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def figures(entries: list[dict], records: list[dict], gaps: dict[str, list[dict]], out: Path) -> list[Path]:
    """The study's figures as PNGs under `out`."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out.mkdir(parents=True, exist_ok=True)
    paths = []
    for scenario in sorted({e["scenario"] for e in entries}):
        es = [e for e in entries if e["scenario"] == scenario and "total_cost_usd" in e]
        if not es:
            continue
        floor, sched = es[0]["floor_usd"], es[0]["schedule_usd"]
        tag = scenario

        fig, ax = plt.subplots(figsize=(8, 4))
        names = [e["method"] + (f"\n{e['mix']}" if e["mix"] else "") for e in es]
        means = [e["total_cost_usd"]["mean"] for e in es]
        errs = [e["total_cost_usd"]["ci95"] or 0.0 for e in es]
        ax.bar(range(len(es)), means, yerr=errs, color="tab:blue", capsize=3)
        ax.axhline(floor, color="k", ls="--", label=f"floor ${floor:.2f}")
        ax.axhline(sched, color="tab:orange", ls=":", label=f"schedule ${sched:.2f}")
        ax.set_xticks(range(len(es)), names, rotation=30, ha="right", fontsize=7)
        ax.set_ylabel("converged daily cost ($)")
        lo = min(means + [floor]) - 0.5
        ax.set_ylim(lo, max(means + [sched]) + 0.5)
        ax.set_title(f"{scenario}: cost per method (mean ± 95% CI)")
        ax.legend(fontsize=7)
        paths.append(_save(fig, out / f"{tag}-cost-per-method.png"))

        fig, ax = plt.subplots(figsize=(7, 4))
        if scenario in gaps:  # the paper's chain: schedule -> pre-filled -> empty -> floor
            steps = [(row["component"], row["cost_usd"]) for row in gaps[scenario] if not row["difference"]]
        else:
            steps = (
                [("schedule", sched)]
                + sorted(((e["method"], e["total_cost_usd"]["mean"]) for e in es), key=lambda x: -x[1])
                + [("floor", floor)]
            )
        levels = [c for _, c in steps]
        ax.bar(range(len(steps)), levels, color=["tab:orange"] + ["tab:blue"] * (len(steps) - 2) + ["k"], alpha=0.8)
        for i in range(1, len(steps)):
            delta = levels[i] - levels[i - 1]
            ax.annotate(
                f"{delta:+.2f}",
                (i, levels[i]),
                ha="center",
                va="bottom",
                fontsize=7,
                color="tab:green" if delta <= 0 else "tab:red",
            )
        ax.set_ylim(
            min(levels) - 0.1 * (max(levels) - min(levels) + 0.1),
            max(levels) + 0.15 * (max(levels) - min(levels) + 0.1),
        )
        ax.set_xticks(range(len(steps)), [s[0] for s in steps], rotation=30, ha="right", fontsize=7)
        ax.set_ylabel("daily cost ($)")
        ax.set_title(f"{scenario}: gap decomposition from schedule to floor (labels: change, $)")
        paths.append(_save(fig, out / f"{tag}-gap-decomposition.png"))

        fig, ax = plt.subplots(figsize=(7, 4))
        rs = [r for r in records if r["run"]["scenario"] == scenario]
        for i, e in enumerate(es):
            pts = [
                r["summary"]["converged"]["total_cost_usd"]
                for r in rs
                if r["run"]["method"] == e["method"] and r["run"]["params"] == e["params"]
            ]
            colour = REWARD_COLOURS[reward_scheme(e)]
            ax.scatter(
                [i] * len(pts),
                pts,
                marker="o" if (e["effective_gamma"] or 0.0) < 0.95 else "s",
                facecolors=colour if e["params"].get("observation", "sbsim") == "sbsim" else "none",
                edgecolors=colour,
                alpha=0.8,
            )
        ax.axhline(floor, color="k", ls="--")
        ax.set_xticks(range(len(es)), names, rotation=30, ha="right", fontsize=7)
        ax.set_ylabel("converged cost per seed ($)")
        ax.set_title(
            f"{scenario}: shape γ_eff (o < 0.95, s otherwise), fill observations (hollow: Fourier),\n"
            "colour reward (blue default, orange fixed weights, green time-adaptive)",
            fontsize=8,
        )
        paths.append(_save(fig, out / f"{tag}-ablation-scatter.png"))

        fig, ax = plt.subplots(figsize=(6, 4))
        for e in es:
            f = schedule_fraction(e["mix"])
            if f is not None:
                ax.errorbar(
                    f, e["total_cost_usd"]["mean"], yerr=e["total_cost_usd"]["ci95"] or 0.0, fmt="o", label=e["method"]
                )
        ax.axhline(floor, color="k", ls="--")
        ax.set_xlabel("fraction of schedule transitions in the initial buffer / dataset")
        ax.set_ylabel("converged cost ($)")
        ax.set_title(f"{scenario}: cost against schedule share")
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=6)
        paths.append(_save(fig, out / f"{tag}-schedule-fraction.png"))

        fig, ax = plt.subplots(figsize=(7, 4))
        for e in es:
            mine = [r for r in rs if r["run"]["method"] == e["method"] and r["run"]["params"] == e["params"]]
            curves = [r.get("curve", []) for r in mine]
            if curves and curves[0]:
                its = [c["iteration"] for c in curves[0]]
                mean = np.mean(
                    [[c["total_cost_usd"] for c in cv[: len(its)]] for cv in curves if len(cv) >= len(its)], axis=0
                )
                ax.plot(its, mean, label=e["method"])
        ax.axhline(floor, color="k", ls="--")
        ax.set_xlabel("iteration (SAC) / update (offline)")
        ax.set_ylabel("evaluation cost ($)")
        ax.set_title(f"{scenario}: learning curves (mean over seeds)")
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=6)
        paths.append(_save(fig, out / f"{tag}-learning-curves.png"))
    return paths


def report(results: str | Path, out: str | Path, extra_records: list[str | Path] = ()) -> dict:
    """Merge, validate and write leaderboard.json, leaderboard.md and the figures into `out`.

    `extra_records`: record files from elsewhere (e.g. `sbdata evaluate --out`) merged beside the
    study's. `out` also gets study.json and the merged records, so it can be reported again on its own.
    """
    results, out = Path(results), Path(out)
    if not (results / "study.json").exists():
        raise ValueError(f"{results} is not a study results directory (no study.json)")
    for path in extra_records:
        if not Path(path).is_file():
            raise ValueError(f"record file {path} does not exist")
    study = read_json(results / "study.json", "study marker")
    records, rejected = load_records(results, [Path(p) for p in extra_records])
    entries = merge(records)
    gaps = gap_decomposition(entries)
    board = {
        "study": study["name"],
        "spec_sha256": study["spec_sha256"],
        "entries": entries,
        "gap_decomposition": gaps,
        "rejected": rejected,
    }
    jsonschema.validate(board, _schema("leaderboard.schema.json"))
    out.mkdir(parents=True, exist_ok=True)
    write_json(out / "leaderboard.json", board)
    write_text_atomic(out / "leaderboard.md", markdown(entries, gaps) + "\n")
    paths = figures(entries, records, gaps, out / "figures")
    if out.resolve() != results.resolve():
        write_json(out / "study.json", study, sort_keys=False)
        (out / "records").mkdir(exist_ok=True)
        for r in records:
            write_json(out / "records" / f"{r['run']['run_id']}.json", r)
    return {"entries": len(entries), "records": len(records), "rejected": rejected, "figures": [str(p) for p in paths]}
