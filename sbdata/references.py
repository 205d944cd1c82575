"""The reference days every score is measured against: the floor, the schedule and random actions.

All three run on the scenario's evaluation day (its occupancy seed) with the same env config as the
policy being scored. The floor is the searched floor (`sbdata.floor_search`: the cheapest hourly
setpoint schedule found with comfort no worse than the schedule's) where one was searched for the
building and day, else min-action; the schedule is the rule-based baseline; random is uniform random
actions, averaged over `RANDOM_SEEDS` policy seeds.

The normalised score follows D4RL's convention on cost: 0 = random actions, 100 = the floor. Scores
above 100 beat the floor; below 0, random actions do better.
"""

from __future__ import annotations

import numpy as np

from sbdata.env import EnvConfig
from sbdata.evaluate import DayTotals, run_episodes
from sbdata.policies import Bounds, make_policy
from sbdata.sim.clock import utc_offset_hours

RANDOM_SEEDS = 5  # policy seeds 0..4 of the random reference, one episode each on the evaluation day


def rule_policy(name: str, config: EnvConfig, seed: int = 0, setpoints: tuple[float, float] | None = None):
    """A built-in policy for `config`'s action bounds and clock; `setpoints` (water, air K) for "constant"."""
    sc = config.resolve()
    bounds = Bounds(sc.water_bounds_k, sc.air_bounds_k)
    water_k, air_k = setpoints or (None, None)
    return make_policy(name, bounds, seed=seed, utc_offset_h=utc_offset_hours(sc.start_utc), water_k=water_k,
                       air_k=air_k, config=config)  # fmt: skip


def mean_day(days: list[DayTotals]) -> dict:
    """The field-wise mean of several days' totals (a dict like `DayTotals.to_dict()`)."""
    skip = ("steps", "seed", "date")
    out = {k: float(np.mean([getattr(d, k) for d in days])) for k in days[0].to_dict() if k not in skip}
    return {**out, "steps": days[0].steps, "seed": days[0].seed}


def evaluation_dates(config: EnvConfig) -> list[str] | None:
    """The days evaluations run on: a day-sampling scenario's held-out dates, else None (its one start)."""
    sc = config.resolve()
    return sc.held_out_dates() if sc.sample_days else None


def training_dates(config: EnvConfig, n: int = 7) -> list[str] | None:
    """`n` of a day-sampling scenario's training dates, evenly spread, for the training-day evaluation."""
    sc = config.resolve()
    if not sc.sample_days:
        return None
    dates = sc.training_dates()
    return [dates[i] for i in np.linspace(0, len(dates) - 1, min(n, len(dates))).round().astype(int)]


def floor_policy_name(config: EnvConfig, date: str | None = None) -> str:
    """The floor's policy: "floor" (the searched floor, comfort no worse than the schedule's) where one was
    searched for this building and day (for a day-sampling scenario: for `date`; `sbdata floor-search`),
    else "min-action"."""
    from sbdata.floor_search import load_floors

    floors = load_floors(config)
    if floors is None or ("dates" in floors and date not in floors["dates"]):
        return "min-action"
    return "floor"


def reference_days(config: EnvConfig, seed: int | None = None, date: str | None = None) -> dict:
    """{"floor", "schedule", "random", "floor_policy"}: each a day's totals (a dict) on occupancy seed
    `seed` (default: the scenario's evaluation seed) and, for a day-sampling scenario, on `date`;
    "random" is the mean over `RANDOM_SEEDS` policy seeds; "floor_policy" names the policy of "floor"
    (`floor_policy_name`)."""
    seed = config.resolve().evaluation_seed if seed is None else seed
    dates = None if date is None else [date]
    floor_policy = floor_policy_name(config, date)
    floor = run_episodes(config, rule_policy(floor_policy, config), [seed], dates)[0]
    schedule = run_episodes(config, rule_policy("schedule", config), [seed], dates)[0]
    random = [
        run_episodes(config, rule_policy("random", config, seed=s), [seed], dates)[0] for s in range(RANDOM_SEEDS)
    ]
    return {
        "floor": floor.to_dict(),
        "schedule": schedule.to_dict(),
        "random": {**mean_day(random), **({"date": date} if date else {})},
        "floor_policy": floor_policy,
    }


def mean_references(config: EnvConfig, dates: list[str], seed: int | None = None) -> dict:
    """`reference_days` of every date, averaged field-wise (the per-date days under "days")."""
    days = [reference_days(config, seed, d) for d in dates]
    out = {k: _mean_dicts([r[k] for r in days]) for k in ("floor", "schedule", "random")}
    return {**out, "floor_policy": days[0]["floor_policy"], "dates": list(dates), "days": days}


def _mean_dicts(rows: list[dict]) -> dict:
    return {k: float(np.mean([r[k] for r in rows])) for k in rows[0] if k not in ("steps", "seed", "date")}


def normalised_score(cost_usd: float, floor_usd: float, random_usd: float) -> float | None:
    """100 x (random - cost) / (random - floor): 0 = random actions, 100 = the floor; None if they tie."""
    span = random_usd - floor_usd
    return 100.0 * (random_usd - cost_usd) / span if span > 0 else None


def scored(day: dict, reference: dict) -> dict:
    """A day's totals with its gap to the floor (USD, %) and normalised score against `reference`."""
    floor = reference["floor"]["total_cost_usd"]
    cost = day["total_cost_usd"]
    return {
        **{k: v for k, v in day.items() if k not in ("seed", "steps")},
        "gap_to_floor_usd": cost - floor,
        "gap_to_floor_pct": 100.0 * (cost - floor) / floor,
        "normalised_score": normalised_score(cost, floor, reference["random"]["total_cost_usd"]),
    }
