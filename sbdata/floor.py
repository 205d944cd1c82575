"""The energy floor of a scenario (`sbdata floor`): min-action days and the schedule baseline beside them.

Rows, each one episode on the scenario's evaluation day (occupants seeded like sbsim):
- `schedule`, `schedule-sbsim`: the rule-based baselines (intended and sbsim's effective hours);
- `min-action`: both setpoints at the bottom of the normal range (310 K water, 285 K air): the floor;
- `min-action-300K`: the same with the water range expanded down to 300 K (the paper's expanded space);
- `min-action-290K`: expanded to 290 K, where sbsim's `water_temp < outside_temp` assert fires in summer;
  the row reports the error instead of totals when it does;
- `best-constant`: the cheapest of a grid of constant setpoints (water 310-355 K by 5 K, air 285-300 K
  by 5 K), by default at zone fidelity only. In summer it is the floor itself; in winter, where zones
  heat, it is not min-action.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from sbdata.env import EnvConfig
from sbdata.evaluate import run_episodes
from sbdata.policies import Bounds, make_policy
from sbdata.sim.clock import utc_offset_hours
from sbdata.sim.errors import WaterBelowOutsideError

ROWS = (
    ("schedule", "schedule", None),
    ("schedule-sbsim", "schedule-sbsim", None),
    ("min-action", "min-action", None),
    ("min-action-300K", "min-action", 300.0),
    ("min-action-290K", "min-action", 290.0),
)


def measure_floor(config: EnvConfig, scan: bool | None = None) -> dict:
    """Every row's totals (or its error), plus the floor and the schedule gap. Costs in USD/day.

    scan: add the best-constant row (40 days); by default only at zone fidelity, where it takes a second.
    """
    scenario = config.resolve()
    seed = scenario.evaluation_seed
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
            row.update(run_episodes(cfg, policy, [seed])[0].to_dict())
        except WaterBelowOutsideError as exc:
            row["error"] = str(exc)
        rows.append(row)
    if config.fidelity == "zone" if scan is None else scan:
        rows.append(best_constant(config))
    by = {r["row"]: r for r in rows}
    floor = by["min-action"]["total_cost_usd"]
    for r in rows:
        if "total_cost_usd" in r:
            r["gap_to_floor_usd"] = r["total_cost_usd"] - floor
            r["gap_to_floor_pct"] = 100.0 * (r["total_cost_usd"] - floor) / floor
    return {
        "scenario": scenario.name,
        "fidelity": config.fidelity,
        "calibrated": scenario.calibrated,
        "physics": scenario.physics,
        "evaluation_seed": seed,
        "start_local": scenario.start_local,
        "days": scenario.days,
        "floor_usd_per_day": floor / scenario.days,
        "rows": rows,
        "note": "costs are true costs; sbsim's 160 kW cap applies only inside the reward's C2 term "
        "(electricity_cost_capped_usd)",
    }


SCAN_WATER_K = np.arange(310.0, 355.1, 5.0)
SCAN_AIR_K = np.arange(285.0, 300.1, 5.0)


def best_constant(config: EnvConfig) -> dict:
    """The cheapest constant setpoints of the scan, all days run side by side in one vector env."""
    sc = config.resolve()
    water, air = (a.ravel() for a in np.meshgrid(SCAN_WATER_K, SCAN_AIR_K, indexing="ij"))
    bounds = Bounds(sc.water_bounds_k, sc.air_bounds_k)
    actions = bounds.to_action(water, air)
    days = run_episodes(config, lambda obs, t: actions, [sc.evaluation_seed] * len(water))
    best = int(np.argmin([d.total_cost_usd for d in days]))
    return {
        "row": "best-constant",
        "policy": f"constant {water[best]:g} K water, {air[best]:g} K air (best of {len(water)})",
        "water_bounds_k": list(sc.water_bounds_k),
        **days[best].to_dict(),
    }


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
