"""A page per scenario (`sbdata.scenarios.get_scenario`): its day(s) and weather, the reset field's statistics,
the searched floors with their comfort, the end-use split, and the zone network's validation against the grid,
all from the files the package ships (`sbdata/data/floor`, `reset`, `zone`)."""

from __future__ import annotations

import contextlib
import json
from pathlib import Path

import numpy as np

from sbdata.scenario import ScenarioError
from sbdata.site import plots
from sbdata.site.html import a, cell, esc, facts, figure, num, simple_table, table
from sbdata.site.plots import K


def _floor_files(name: str, data_dir: Path) -> list[tuple[Path, dict]]:
    out = []
    for path in sorted((data_dir / "floor").glob(f"{name}-*.json")):
        found = json.loads(path.read_text())
        if found.get("scenario") == name:
            out.append((path, found))
    return out


def _digests(name: str) -> dict[str, str]:
    """The floor digest of the scenario's default settings, and of its node-mean network (zone_modes=0)."""
    from sbdata.env import make_config
    from sbdata.floor_store import scenario_digest

    out = {scenario_digest(make_config(scenario=name)): "the scenario's default settings"}
    out.setdefault(
        scenario_digest(make_config(scenario=name, zone_modes=0)), "the node-mean zone network (zone_modes=0)"
    )
    with contextlib.suppress(ScenarioError):  # only the realistic days and week scenarios take it
        projected = make_config(scenario=name, zone_model="projected")
        out.setdefault(scenario_digest(projected), 'the projected zone model (zone_model="projected")')
    return out


def _day_row(label: str, day: dict, limit: float | None = None) -> list[str]:
    return [
        esc(label),
        num(day["total_cost_usd"]),
        num(day["electricity_cost_usd"]),
        num(day["gas_cost_usd"], 3),
        num(day["co2_kg"]),
        num(day["comfort_violation_pct"], 2),
        num(limit, 2),
    ]


FLOOR_HEADERS = ["policy", "cost $", "electricity $", "gas $", "CO2 kg", "comfort viol. %", "comfort limit %"]


def _floors(site, page: str, name: str, found: dict, tag: str) -> list[str]:
    """The floor tables (and end-use figure) of one floor file."""
    out = []
    if "dates" in found:
        rows = []
        for date, d in sorted(found["dates"].items()):
            c = d["constrained"]
            rows.append(
                [
                    esc(date),
                    num(d["schedule"]["total_cost_usd"]),
                    num(d["schedule"]["comfort_violation_pct"], 2),
                    num(c["day"]["total_cost_usd"]),
                    num(c["day"]["comfort_violation_pct"], 2),
                    num(c["comfort_limit_pct"], 2),
                    "yes" if c.get("feasible") else "no",
                ]
            )
        out.append(
            simple_table(
                [
                    "date",
                    "schedule $",
                    "schedule comfort %",
                    "floor $",
                    "floor comfort %",
                    "comfort limit %",
                    "feasible",
                ],
                rows,
                caption="The searched floor per date (evaluation seed 17321)",
            )
        )
        first = sorted(found["dates"])[0]
        d = found["dates"][first]
        split = [("schedule", d["schedule"]), ("floor", d["constrained"]["day"])]
        title = f"{name}, {first}: daily cost by end use"
    else:
        con, unc = found["constrained"], found["unconstrained"]
        starts = unc.get("start_points", {})
        rows = [_day_row("schedule", found["schedule"])]
        if "min-action" in starts:
            rows.append(_day_row("min-action", starts["min-action"]))
        if "best-constant" in starts:
            rows.append(_day_row("best constant setpoints", starts["best-constant"]))
        rows.append(
            _day_row("searched floor (comfort no worse than the schedule)", con["day"], con["comfort_limit_pct"])
        )
        rows.append(_day_row("searched, no comfort limit", unc["day"]))
        out.append(simple_table(FLOOR_HEADERS, rows, caption=esc(found.get("measured_on", ""))))
        grid = con.get("grid")
        if grid:
            out.append(
                simple_table(
                    FLOOR_HEADERS,
                    [_day_row(k, v) for k, v in grid.items()],
                    caption="Confirmed at grid fidelity (the searched schedule, min-action and the schedule)",
                )
            )
        split = [("schedule", found["schedule"])]
        if "min-action" in starts:
            split.append(("min-action", starts["min-action"]))
        if "best-constant" in starts:
            split.append(("best constant", starts["best-constant"]))
        split.append(("floor", con["day"]))
        title = f"{name}: daily cost by end use"
    target = f"scenarios/{name}-end-use-{tag}.png"
    plots.end_use(split, title, site.path(target))
    out.append(figure(page, target, "the end-use split: fans, pumps, AHU thermal and boiler gas"))
    return out


def _reset(site, page: str, sc, data_dir: Path) -> list[str]:
    path = data_dir / "reset" / f"{sc.reset_key()}.npz"
    if not path.exists():
        return [f"<p>No stored reset field ({esc(path.name)}): it is computed on first use.</p>"]
    with np.load(path, allow_pickle=False) as z:
        nodes = np.asarray(z["nodes"], float)
    labels = sc.run_dates() if nodes.ndim == 2 else None
    if nodes.ndim == 2 and labels and sc.start_local[:10] in labels:
        start = nodes[labels.index(sc.start_local[:10])]
    else:
        start = nodes if nodes.ndim == 1 else nodes[0]
    rows = [
        [
            esc(f"{sc.start_local[:10]} 00:00"),
            str(start.size),
            num(start.mean() - K),
            num(start.std()),
            num(start.min() - K),
            num(start.max() - K),
        ]
    ]
    if nodes.ndim == 2:
        rows.append(
            [
                esc(f"all {nodes.shape[0]} days of the run"),
                str(nodes.shape[1]),
                num(nodes.mean() - K),
                num(nodes.std()),
                num(nodes.min() - K),
                num(nodes.max() - K),
            ]
        )
    target = f"scenarios/{sc.name}-reset.png"
    title = f"{sc.name}: reset field ({sc.reset_key()})"
    plots.reset_field(nodes, labels, title, site.path(target))
    return [
        f"<p>Stored in <code>sbdata/data/reset/{esc(path.name)}</code>: the zone network's node temperatures at "
        + ("each day's local midnight of the continuous run" if nodes.ndim == 2 else "the episode's start")
        + f" ({esc(sc.reset)} reset: "
        + (
            f"{sc.spinup_days:g} days of the {esc(sc.spinup_policy)} policy before"
            if sc.reset == "operational"
            else f"{sc.conditioned_days:g} conditioned days before"
        )
        + ").</p>",
        simple_table(["field", "nodes", "mean °C", "sd K", "min °C", "max °C"], rows),
        figure(page, target, "reset field node temperatures"),
    ]


def _validation(name: str, data_dir: Path) -> list[str]:
    """Tables of the zone network's validation reports for the scenario (`sbdata fit-zone`)."""
    out = []
    for path in sorted((data_dir / "zone").glob("*-report.json")):
        report = json.loads(path.read_text())
        head = f"<code>sbdata/data/zone/{esc(path.name)}</code>"
        if "networks" in report and name in report["networks"]:
            rows = [
                [
                    esc(d["start"]),
                    esc(d["policy"]),
                    num(d["zone_temp_rmse_k"], 3),
                    num(d["zone_temp_max_abs_k"], 3),
                    num(100 * d["cost_rel_err"], 2, signed=True),
                    "yes" if d.get("used_in_fit") else "no",
                ]
                for d in report["days"]
                if d.get("scenario") == name
            ]
            if rows:
                out.append(
                    simple_table(
                        ["start", "policy", "RMSE K", "max |err| K", "cost error %", "in the fit"],
                        rows,
                        caption=f"Zone network against the grid, {head}",
                    )
                )
        elif report.get("scenario") == name:
            held = [d for d in report["days"] if not d.get("used_in_fit")]
            by_policy = {}
            for d in held:
                by_policy.setdefault(d["policy"], []).append(d)
            rows = [
                [
                    esc(p),
                    str(len(ds)),
                    num(np.mean([d["zone_temp_rmse_k"] for d in ds]), 3),
                    num(max(d["zone_temp_rmse_k"] for d in ds), 3),
                    num(100 * np.mean([abs(d["cost_rel_err"]) for d in ds]), 2),
                ]
                for p, ds in sorted(by_policy.items())
            ]
            caption = f"Held-out days, {_which_model(report)}, {head}"
            out.append(
                simple_table(
                    ["policy", "days", "mean RMSE K", "worst RMSE K", "mean |cost error| %"], rows, caption=caption
                )
            )
        elif report.get("week", {}).get("scenario") == name:
            rows = [
                [
                    esc(r["policy"]),
                    num(r["zone_temp_rmse_k"], 3),
                    num(r["zone_temp_max_abs_k"], 3),
                    num(100 * r["cost_rel_err"], 2, signed=True),
                    num(r.get("worst_day_rmse_k"), 3),
                ]
                for r in report["week"]["rows"]
            ]
            caption = f"The week from {esc(report['week'].get('start'))}, {_which_model(report)}, {head}"
            out.append(
                simple_table(
                    ["policy", "RMSE K", "max |err| K", "cost error %", "worst day RMSE K"], rows, caption=caption
                )
            )
    return out or ["<p>No validation report ships for this scenario's network.</p>"]


def _box_words(box: dict | None, sc) -> str | None:
    """'the action box water 310–365 K, air 280–300 K' for a floor searched in a box not the scenario's own."""
    if not box or (tuple(box["water_k"]) == sc.water_bounds_k and tuple(box["air_k"]) == sc.air_bounds_k):
        return None
    return "the action box water {:g}–{:g} K, air {:g}–{:g} K".format(*box["water_k"], *box["air_k"])


def _which_model(report: dict) -> str:
    """A days report's model in words: a fitted network's zone_modes, or the projected model's basis."""
    if report.get("model") == "projected":
        return (
            f"the projected model (zone_model=&quot;projected&quot;: {report.get('modes_per_zone')} modes a zone, "
            f"walls by {esc(str(report.get('walls')))}, {report.get('nodes')} unknowns, no fitted number)"
        )
    return f"zone_modes={report.get('modes_per_zone', 0)} ({report.get('nodes')} nodes)"


def _weather(site, page: str, sc) -> str:
    dates = sc.sampled_dates() or [sc.start_local[:10]]
    days = len(dates) if sc.sampled_dates() else sc.days
    start = sc.date_start_utc(dates[0]) if sc.run_start else sc.start_utc
    t = start + np.arange(days * 288 + 1) * 300.0
    temp = np.asarray(sc.weather().temperature(t), float)
    held = set(sc.held_out_dates())
    spans = [(float(i), float(i + 1), "tab:orange") for i, d in enumerate(dates) if d in held]  # days
    target = f"scenarios/{sc.name}-weather.png"
    what = " (held-out dates shaded)" if held else ""
    plots.weather((t - start) / 3600.0, temp, spans, f"{sc.name}: outside temperature{what}", site.path(target))
    return figure(page, target, f"outside temperature, {sc.weather_model} model{what}")


def write_scenarios(site, ctx: dict) -> None:
    from sbdata.scenarios import DATA_DIR, SCENARIOS, get_scenario

    rows = []
    for name in SCENARIOS:
        sc = get_scenario(name)
        page = f"scenarios/{name}.html"
        datasets = [(pid, target) for pid, target in ctx["dataset_pages"].items() if pid.split("/")[1] == name]
        entries = ctx["scenario_entries"].get(name, [])
        rows.append(
            (
                [
                    cell(a("scenarios/index.html", page, name), name, raw=True),
                    cell(sc.description, cls="wrap"),
                    cell(str(sc.days), sc.days),
                    cell(sc.weather_model),
                    cell(str(len(datasets)), len(datasets)),
                    cell(str(len(entries)), len(entries)),
                ],
                {},
            )
        )
        settings = [
            ("start (US/Pacific)", esc(sc.start_local)),
            ("days an episode", str(sc.days)),
            (
                "weather",
                esc(f"{sc.weather_model}, {sc.sinusoid_k[0] - K:.0f}-{sc.sinusoid_k[1] - K:.0f} °C")
                + (esc(f", seed {sc.weather_seed}") if sc.weather_model == "daily" else ""),
            ),
            ("reset field", esc(f"{sc.reset} ({sc.reset_key()})")),
            ("zone network", esc(f"{sc.network_name()} (zone_modes={sc.zone_modes})")),
            ("action bounds K", esc(f"water {sc.water_bounds_k}, air {sc.air_bounds_k}")),
            ("evaluation seed", str(sc.evaluation_seed)),
            ("reward electricity cap", f"{sc.reward_max_electricity_w / 1000:g} kW"),
        ]
        if sc.sampled_dates():
            settings.append(("training dates", esc(", ".join(sc.training_dates()))))
            settings.append(("held-out dates", esc(", ".join(sc.held_out_dates()))))
        body = [facts(settings), "<h2>Weather</h2>", _weather(site, page, sc), "<h2>Reset field</h2>"]
        body += _reset(site, page, sc, DATA_DIR)
        body.append('<h2 id="floors">Floors, comfort and the end-use split</h2>')
        labels = _digests(name)
        files = _floor_files(name, DATA_DIR)
        files.sort(key=lambda pf: labels.get(pf[1].get("digest")) != "the scenario's default settings")
        for i, (path, found) in enumerate(files):
            which = labels.get(found.get("digest")) or _box_words(found.get("action_box"), sc) or "other settings"
            body.append(f"<h3>For {esc(which)}: <code>sbdata/data/floor/{esc(path.name)}</code></h3>")
            body += _floors(site, page, name, found, str(i))
        if not files:
            body.append("<p>No searched floor ships for this scenario (<code>sbdata floor-search</code>).</p>")
        body.append("<h2>The zone network against the grid</h2>")
        body += _validation(name, DATA_DIR)
        if datasets:
            links = ", ".join(a(page, target, pid) for pid, target in sorted(datasets))
            body.append(f"<h2>Datasets</h2><p>{links}</p>")
        if entries:
            links = ", ".join(a(page, target, label) for target, label in entries)
            body.append(f"<h2>Leaderboard entries</h2><p>{links}</p>")
        docs = [a(page, ctx["docs"][k], k) for k in ("docs/calibration.md", "docs/validation.md") if k in ctx["docs"]]
        if docs:
            body.append(f"<p>How the scenarios were calibrated and validated: {', '.join(docs)}.</p>")
        site.page(page, f"Scenario {name}", "".join(body), lead=esc(sc.description))
    headers = [
        ("scenario", "text"),
        ("description", "text"),
        ("days", "num"),
        ("weather", "text"),
        ("datasets", "num"),
        ("leaderboard entries", "num"),
    ]
    site.page(
        "scenarios/index.html",
        "Scenarios",
        table(headers, rows, table_id="scenarios"),
        lead="The SB1 scenarios (<code>sbdata.scenarios</code>): their days, weather, reset fields, floors and "
        "zone networks.",
    )
