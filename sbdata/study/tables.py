"""The leaderboard as Markdown: one row per entry, then the bias tables."""

from __future__ import annotations

from sbdata.study.leaderboard import OWN_BOX_REFERENCE


def _cell(interval: dict | None, fmt: str) -> str:
    return "" if interval is None else fmt.format(interval["mean"])


def markdown(
    entries: list[dict],
    gaps: dict[str, list[dict]],
    bias: dict[str, list[dict]] | None = None,
    ablations: dict[str, list[dict]] | None = None,
) -> str:
    lines = [
        "| scenario | measured on | method | mix | budget | γ_eff | seeds | converged | cost $ (mean ± 95% CI) "
        "| held-out $ | training days $ | electricity $ | gas $ | CO2 kg | comfort % | gap to floor | score |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for e in entries:
        if "deterministic_cost_usd" in e:
            cost = e["deterministic_cost_usd"]
            lines.append(
                f"| {e['scenario']} | {e['measured_on']} | {e['method']} | | | | | | {cost:.2f} | | | | | | | | |"
            )
            continue
        ci = e["total_cost_usd"]["ci95"]
        cost = f"{e['total_cost_usd']['mean']:.2f}" + (f" ± {ci:.2f}" if ci is not None else "")
        held = e.get("held_out_total_cost_usd")
        held_text = "" if held is None else f"{held['mean']:.2f}" + (f" ± {held['ci95']:.2f}" if held["ci95"] else "")
        train = e.get("training_total_cost_usd")
        train_text = (
            "" if train is None else f"{train['mean']:.2f}" + (f" ± {train['ci95']:.2f}" if train["ci95"] else "")
        )
        if e["kind"] == "evaluation":
            conv = ""
        else:
            conv = "unknown" if e["converged_seeds"] is None else f"{e['converged_seeds']}/{len(e['seeds'])}"
        gamma = "" if e["effective_gamma"] is None else f"{e['effective_gamma']:.3f}"
        lines.append(
            f"| {e['scenario']} | {e['measured_on']} | {e['method']} | {e['mix'] or ''} | {budget_label(e)} | "
            f"{gamma} | {len(e['seeds'])} | {conv} | {cost} | {held_text} | {train_text} | "
            f"{e['electricity_cost_usd']['mean']:.2f} | {e['gas_cost_usd']['mean']:.3f} | {e['co2_kg']['mean']:.2f} | "
            f"{e['comfort_violation_pct']['mean']:.1f} | {e['gap_to_floor_pct']['mean']:+.2f}% | "
            f"{_cell(e['normalised_score'], '{:.0f}')} |"
        )
    lines += [
        "",
        "converged: seeds whose last evaluations met the convergence criterion (`sbdata.train.common.convergence`; "
        "unknown for records of sbdata 0.1, which did not test it). For day-sampling scenarios (sb1-*-days) the "
        "cost is the mean over the held-out dates and 'training days $' the mean over training dates. "
        "score: 100 x (random - cost) / (random - floor), D4RL's convention on daily cost (0 = random actions, "
        "100 = the floor); empty for records without a random reference.",
    ]
    if any(e["method"] == OWN_BOX_REFERENCE for e in entries):
        lines[-1] += (
            " Where 'measured on' names a run's own bounds and no floor is stored for that box, its gap to floor and "
            "score are against min-action in the box, which a policy can beat (a negative gap, a score above 100)."
        )
    for scenario, rows in gaps.items():
        lines += ["", f"Gap decomposition, {scenario} (the paper's Table 2):", "", "| component | cost $ | % of gap |"]
        lines.append("|---|---|---|")
        for row in rows:
            share = "" if row["share_of_gap_pct"] is None else f"{row['share_of_gap_pct']:.0f}%"
            cost = f"{row['cost_usd']:+.2f}" if row.get("difference") else f"{row['cost_usd']:.2f}"
            lines.append(f"| {row['component']} | {cost} | {share} |")
    for scenario, rows in (bias or {}).items():
        lines += _bias_table(
            rows,
            f"Buffer bias, {scenario}: pre-filled minus empty-buffer SAC (converged cost; Welch 95% CI and p; "
            "permutation p, exact up to 200,000 splits; one-sided 95% upper bound, plain and Bonferroni-adjusted "
            "over the m comparisons of this leaderboard; the smallest difference the seeds could detect at 80% "
            "power, at their observed spread; the difference at the iteration every run of both groups reached):",
        )
    for scenario, rows in (ablations or {}).items():
        lines += _bias_table(
            rows,
            f"Ablations, {scenario}: each pre-filled ablation minus its empty-buffer baseline (the same settings "
            "with an empty buffer; for kept demonstrations, plain SAC's), with the statistics of the buffer-bias "
            "table, Bonferroni-adjusted over the m ablation rows:",
        )
    return "\n".join(lines)


def _bias_table(rows: list[dict], title: str) -> list[str]:
    """Markdown lines of buffer-bias rows (`buffer_bias`, `ablation_bias`) under `title`."""
    lines = [
        "",
        title,
        "",
        "| pre-filled | empty | budget | seeds (pre-filled / empty) | converged seeds | difference $ | 95% CI $ | p | "
        "permutation p | upper 95% $ (Bonferroni, m) | detectable $ | at iteration: difference $ [95% CI] |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        ci = "" if r["ci95_usd"] is None else f"[{r['ci95_usd'][0]:+.2f}, {r['ci95_usd'][1]:+.2f}]"
        p = "" if r["p_value"] is None else f"{r['p_value']:.3f}"
        perm = "" if r.get("permutation_p") is None else f"{r['permutation_p']:.3f}"
        upper = (
            f"{r['upper95_usd']:+.2f} ({r['upper95_bonferroni_usd']:+.2f}, {r['comparisons']})"
            if "upper95_usd" in r
            else ""
        )
        mde = "" if r["min_detectable_usd"] is None else f"{r['min_detectable_usd']:.2f}"
        counts = zip(r["converged"], (r["n_prefilled"], r["n_empty"]), strict=True)
        conv = ", ".join("unknown" if k is None else f"{k}/{n}" for k, n in counts)
        at = r.get("at_common_iteration")
        at_text = ""
        if at is not None:
            at_ci = "" if at["ci95_usd"] is None else f" [{at['ci95_usd'][0]:+.2f}, {at['ci95_usd'][1]:+.2f}]"
            at_text = f"{at['iteration']}: {at['difference_usd']:+.2f}{at_ci}"
        lines.append(
            f"| {r['prefilled']} {r['mix']} | {r['empty']} | {r['budget']['iterations']} it | "
            f"{r['n_prefilled']} / {r['n_empty']} | {conv} | {r['difference_usd']:+.2f} | {ci} | {p} | {perm} | "
            f"{upper} | {mde} | {at_text} |"
        )
    return lines


def budget_label(entry: dict) -> str:
    if entry.get("kind") == "evaluation":
        return "evaluated"
    b = entry["budget"]
    return f"{b['iterations']} it" if entry["algorithm"] == "sac" else f"{b['offline_updates']} upd"
