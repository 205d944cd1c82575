"""The energy floor of a scenario (`sbdata floor`): min-action days and the schedule baseline beside them.

Rows, each one episode on the scenario's evaluation day (occupants seeded like sbsim):
- `schedule`, `schedule-sbsim`: the rule-based baselines (intended and sbsim's effective hours);
- `min-action`: both setpoints at the bottom of the normal range (310 K water, 285 K air);
- `min-action-300K`: the same with the water range expanded down to 300 K (the paper's expanded space);
- `min-action-290K`: expanded to 290 K, where sbsim's `water_temp < outside_temp` assert fires in summer;
  the row reports the error instead of totals when it does;
- `best-constant`: the cheapest of a grid of constant setpoints (water 310-355 K by 5 K, air 285-300 K
  by 5 K), by default at zone fidelity only;
- `searched-unconstrained`, `searched-constrained`: the searched floors (`sbdata.floor_search`), where
  `sbdata floor-search` was run for this building and day. The constrained one (comfort no worse than
  the schedule's) is the floor every gap and score is measured against; without it, min-action is.
`beats_the_floor` names any row with the scenario's bounds and comfort held that costs more than a
cent less than the floor: the search missed it, and the floor is not the floor.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from sbdata.env import EnvConfig
from sbdata.floor_store import load_floors
from sbdata.policies import Bounds, make_policy
from sbdata.policies.hourly import hourly_policy
from sbdata.rollout import DayTotals, run_episodes
from sbdata.sim.errors import WaterBelowOutsideError
from sbdata.sim.inputs.clock import utc_offset_hours

ROWS = (
    ("schedule", "schedule", None),
    ("schedule-sbsim", "schedule-sbsim", None),
    ("min-action", "min-action", None),
    ("min-action-300K", "min-action", 300.0),
    ("min-action-290K", "min-action", 290.0),
)


def measure_floor(config: EnvConfig, scan: bool | None = None, date: str | None = None) -> dict:
    """Every row's totals (or its error), the searched floors, and the gap of each row to the floor.

    Costs in USD/day. The floor is the constrained searched floor where one was searched for this
    building and day (`sbdata floor-search`), else min-action. scan: add the best-constant row
    (40 days); by default only at zone fidelity, where it takes a second. A day-sampling scenario is
    measured on `date` (default: its first held-out date).
    """
    scenario = config.resolve()
    seed = scenario.evaluation_seed
    if scenario.sample_days:
        date = date or scenario.held_out_dates()[0]
    elif date is not None:
        raise ValueError(f"--date applies to day-sampling scenarios; {scenario.name} has one day")
    dates = None if date is None else [date]
    rows = []
    for label, policy_name, water_low in ROWS:
        cfg = config
        if water_low is not None:
            cfg = replace(config, water_bounds_k=(water_low, scenario.water_bounds_k[1]))
        sc = cfg.resolve()
        bounds = Bounds(sc.water_bounds_k, sc.air_bounds_k)
        policy = make_policy(policy_name, bounds, utc_offset_h=utc_offset_hours(sc.start_utc))
        row = {"row": label, "policy": policy_name, "water_bounds_k": list(sc.water_bounds_k)}
        try:
            row.update(run_episodes(cfg, policy, [seed], dates)[0].to_dict())
        except WaterBelowOutsideError as exc:
            row["error"] = str(exc)
        rows.append(row)
    if config.fidelity == "zone" if scan is None else scan:
        rows += best_constants(config, date)
    floors = load_floors(config)
    if floors is not None and "dates" in floors:  # per date: the constrained floor of `date`, if searched
        floors = floors["dates"].get(date)
    bounds = Bounds(scenario.water_bounds_k, scenario.air_bounds_k)
    for kind in ("unconstrained", "constrained"):
        if floors is None or kind not in floors:
            continue
        found = floors[kind]
        limit = found["comfort_limit_pct"]
        day = run_episodes(config, hourly_policy(found["water_k"], found["air_k"], bounds), [seed], dates)[0]
        rows.append(
            {
                "row": f"searched-{kind}",
                "policy": "24 hourly setpoint pairs (CMA-ES)"
                + (
                    ""
                    if limit is None
                    else f", comfort <= {limit:.2f}%"
                    + (" (the scenario's limit)" if scenario.comfort_limit_pct is not None else " (the schedule's)")
                ),
                "water_bounds_k": list(scenario.water_bounds_k),
                **day.to_dict(),
            }
        )
    by = {r["row"]: r for r in rows}
    floor_row = by.get("searched-constrained", by["min-action"])
    floor = floor_row["total_cost_usd"]
    for r in rows:
        if "total_cost_usd" in r:
            r["gap_to_floor_usd"] = r["total_cost_usd"] - floor
            r["gap_to_floor_pct"] = 100.0 * (r["total_cost_usd"] - floor) / floor
    limit = by["schedule"]["comfort_violation_pct"]  # the floor's comfort limit: the scenario's, else the schedule's
    limit = limit if scenario.comfort_limit_pct is None else scenario.comfort_limit_pct
    beaten = [
        r["row"]
        for r in rows
        if "total_cost_usd" in r
        and r["water_bounds_k"] == list(scenario.water_bounds_k)
        and r["comfort_violation_pct"] <= limit + 1e-9
        and r["total_cost_usd"] < floor - FLOOR_TOLERANCE_USD
    ]
    return {
        "scenario": scenario.name,
        "fidelity": config.fidelity,
        "calibrated": scenario.calibrated,
        "reset": scenario.reset if scenario.calibrated else f"uniform {scenario.uniform_reset_k:g} K",
        "physics": scenario.physics,
        "evaluation_seed": seed,
        "start_local": scenario.start_local if date is None else f"{date}T00:00",
        "days": scenario.days,
        "floor_row": floor_row["row"],
        "floor_usd_per_day": floor / scenario.days,
        "searched": None if floors is None else {k: floors[k] for k in ("unconstrained", "constrained") if k in floors},
        "beats_the_floor": beaten,
        "rows": rows,
        "note": "costs are true costs; the reward's electricity cap (reward_max_electricity_w: "
        f"{scenario.reward_max_electricity_w / 1e3:g} kW here) applies only inside its C2 and C3 terms "
        "(electricity_cost_capped_usd)",
    }


FLOOR_TOLERANCE_USD = 0.01  # a row this much below the floor, comfort held, means the search missed it


SCAN_WATER_STEPS = 10  # the scan's water setpoints, bound to bound (5 K apart in the default 310-355 K box)
SCAN_AIR_STEPS = 4  # its air setpoints, bound to bound (5 K apart in the default 285-300 K box)
COMFORT_SCAN_AIR_STEP_K = 1.0  # the comfort-limited scan: the supply air by the kelvin from its low bound


def scan_setpoints(bounds: Bounds, comfort: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """The scan's water and air setpoints (K), spanning the box `bounds` corner to corner (with `comfort` the air
    by the kelvin): a box of its own is scanned to its own corners."""
    (w0, w1), (a0, a1) = bounds.water_k, bounds.air_k
    air = np.linspace(a0, a1, SCAN_AIR_STEPS)
    if comfort:  # by the kelvin, and the coarse points (which the default box's kelvins already hold)
        air = np.union1d(np.arange(a0, a1 + 1e-9, COMFORT_SCAN_AIR_STEP_K), air)
    return np.linspace(w0, w1, SCAN_WATER_STEPS), air


def _scan(config: EnvConfig, date: str | None = None, comfort: bool = False):
    """The scan's (water, air) setpoints (K) and their days, all run side by side in one vector env."""
    sc = config.resolve()
    bounds = Bounds(sc.water_bounds_k, sc.air_bounds_k)
    water, air = (a.ravel() for a in np.meshgrid(*scan_setpoints(bounds, comfort), indexing="ij"))
    actions = bounds.to_action(water, air)
    dates = None if date is None else [date] * len(water)
    return water, air, run_episodes(config, lambda obs, t: actions, [sc.evaluation_seed] * len(water), dates)


def _cheapest(days: list[DayTotals], keep: np.ndarray) -> int | None:
    """The index of the cheapest day among those `keep` marks (None where it marks none)."""
    cost = np.where(keep, [d.total_cost_usd for d in days], np.inf)
    return None if np.isinf(cost.min()) else int(np.argmin(cost))


def best_constant_setpoints(config: EnvConfig, date: str | None = None) -> tuple[float, float]:
    """The (water, air) setpoints (K) of the cheapest constant policy of the scan (on `date`)."""
    water, air, days = _scan(config, date)
    best = _cheapest(days, np.ones(len(days), bool))
    return float(water[best]), float(air[best])


def best_constants(config: EnvConfig, date: str | None = None) -> list[dict]:
    """The cheapest constant setpoints of the scan (row "best-constant") and, where the scenario has a comfort
    limit, the cheapest that keeps it on a scan of the supply air by the kelvin (row "best-constant-comfort",
    left out where no constant keeps it); one scan serves both, the coarse row reading its coarse points."""
    sc = config.resolve()
    limit = sc.comfort_limit_pct
    water, air, days = _scan(config, date, comfort=limit is not None)
    coarse = np.isin(air, scan_setpoints(Bounds(sc.water_bounds_k, sc.air_bounds_k))[1])
    picks = [("best-constant", coarse, f"best of {coarse.sum()}")]
    if limit is not None:
        within = np.array([d.comfort_violation_pct <= limit + 1e-9 for d in days])
        picks.append(("best-constant-comfort", within, f"best of {len(days)}, comfort <= {limit:g}%"))
    rows = []
    for row, keep, note in picks:
        best = _cheapest(days, keep)
        if best is not None:
            policy = f"constant {water[best]:g} K water, {air[best]:g} K air ({note})"
            bounds = list(sc.water_bounds_k)
            rows.append({"row": row, "policy": policy, "water_bounds_k": bounds, **days[best].to_dict()})
    return rows


def format_floor(result: dict) -> str:
    """The rows as a Markdown table."""
    head = (
        "| row | water range (K) | cost $ | electricity $ | fans $ | AHU $ | pump $ | gas $ | CO2 kg | "
        "comfort viol. % | gap to floor |"
    )
    lines = [head, "|" + "---|" * 11]
    for r in result["rows"]:
        w = f"{r['water_bounds_k'][0]:g}-{r['water_bounds_k'][1]:g}"
        if "error" in r:
            lines.append(f"| {r['row']} | {w} | error: {r['error']} |" + " |" * 8)
            continue
        lines.append(
            f"| {r['row']} | {w} | {r['total_cost_usd']:.2f} | {r['electricity_cost_usd']:.2f} | "
            f"{r['fans_cost_usd']:.2f} | {r['ahu_thermal_cost_usd']:.2f} | {r['pump_cost_usd']:.2f} | "
            f"{r['gas_cost_usd']:.3f} | {r['co2_kg']:.2f} | {r['comfort_violation_pct']:.1f} | "
            f"{r['gap_to_floor_pct']:+.1f}% |"
        )
    return "\n".join(lines)
