"""The searched energy floor: the cheapest open-loop setpoint schedule CMA-ES finds for a scenario's day.

A candidate is 24 hourly (water, air) setpoint pairs, piecewise constant by local hour, as actions in
[-1, 1] (48 numbers). CMA-ES (the `cma` package) minimises the evaluation day's true cost at zone
fidelity, a whole population per generation in one vector env. Two floors:
- unconstrained: the cost alone;
- constrained: the cost, with comfort violations (% of occupied zone-steps) no worse than the scenario's
  `comfort_limit_pct` (the realistic scenarios': 5%), else the schedule's on the same day; a candidate above
  that limit pays `PENALTY_USD_PER_PCT` per point.
min-action, the schedule and the best constant setpoints of `sbdata.floor.best_constant_setpoints` are injected
into the first generation, so the search returns nothing worse than them: where min-action is the
floor, the search finds it. The winners are then confirmed at grid fidelity (`confirm_on_grid`).
"""

from __future__ import annotations

import json
import sys
from dataclasses import asdict, dataclass, replace

import numpy as np
from tqdm import tqdm

from sbdata import __version__
from sbdata.argtypes import SEED_MAX, is_whole
from sbdata.env import EnvConfig
from sbdata.floor import best_constant_setpoints
from sbdata.floor_store import floor_path, scenario_digest, without_reward
from sbdata.jsonfiles import read_json, write_json
from sbdata.policies import Bounds, Policy
from sbdata.policies.hourly import hourly_policy
from sbdata.policies.rules import OCCUPIED_K, SETBACK_K, TIME_ZONE
from sbdata.provenance import evaluation_dates, rule_policy, training_dates
from sbdata.rollout import DayTotals, run_episodes
from sbdata.sim.inputs.clock import local_fields

HOURS = 24
PENALTY_USD_PER_PCT = 100.0  # per percentage point of comfort violation above the limit


@dataclass(frozen=True)
class SearchSettings:
    """CMA-ES settings: one run per step size in `sigmas`, each of `generations`, each from the best
    candidate so far (a broad search, then a local one). popsize None: cma's default, 4 + 3 ln(48) = 15."""

    generations: int = 150
    popsize: int | None = None
    sigmas: tuple[float, ...] = (0.4, 0.1)
    seed: int = 1  # the first run's; run k takes seed + k. cma takes 0 as "seed from the clock"

    def __post_init__(self) -> None:
        top = SEED_MAX - len(self.sigmas) + 1
        if not is_whole(self.seed, 1, top):
            raise ValueError(
                f"the CMA-ES seed must be a whole number in [1, {top}] (run k takes seed + k), got {self.seed!r}"
            )


def _batched(candidates: np.ndarray) -> Policy:
    """One hourly schedule per building: candidates (B, 24, 2) in [-1, 1]."""

    def policy(obs: np.ndarray, t_utc: np.ndarray) -> np.ndarray:
        hour = local_fields(np.asarray(t_utc, np.float64), TIME_ZONE)["hour"]
        return candidates[np.arange(len(candidates)), hour]

    return policy


def to_native(x: np.ndarray, bounds: Bounds) -> tuple[np.ndarray, np.ndarray]:
    """Hourly native (water, air) setpoints (K) of a candidate (48,) of actions."""
    a = np.clip(np.asarray(x, np.float64).reshape(HOURS, 2), -1.0, 1.0)
    w0, w1 = bounds.water_k
    a0, a1 = bounds.air_k
    return w0 + (a[:, 0] + 1.0) * 0.5 * (w1 - w0), a0 + (a[:, 1] + 1.0) * 0.5 * (a1 - a0)


def evaluate_candidates(config: EnvConfig, xs: np.ndarray, seed: int, date: str | None = None) -> list[DayTotals]:
    """Each candidate's day on occupancy seed `seed` (and `date`), all side by side in one vector env."""
    candidates = np.clip(np.asarray(xs, np.float64).reshape(len(xs), HOURS, 2), -1.0, 1.0)
    dates = None if date is None else [date] * len(candidates)
    return run_episodes(config, _batched(candidates), [seed] * len(candidates), dates)


def _start_points(config: EnvConfig, bounds: Bounds, date: str | None = None) -> dict[str, np.ndarray]:
    hour = np.arange(HOURS)
    on = (hour >= 6) & (hour < 19)  # the schedule's comfort hours (weekday hours: a start point only)
    water, air = best_constant_setpoints(config, date)
    points = {
        "min-action": np.full(2 * HOURS, -1.0),
        "best-constant": bounds.to_action(np.full(HOURS, water), np.full(HOURS, air)).ravel(),
        "schedule": bounds.to_action(
            np.where(on, OCCUPIED_K[0], SETBACK_K[0]), np.where(on, OCCUPIED_K[1], SETBACK_K[1])
        ).ravel(),
    }
    return points


def search_floor(
    config: EnvConfig,
    comfort_limit_pct: float | None,
    settings: SearchSettings = SearchSettings(),
    progress: bool = False,
    date: str | None = None,
) -> dict:
    """The cheapest hourly schedule CMA-ES finds (with comfort <= `comfort_limit_pct` when given), on
    the scenario's evaluation day or, for a day-sampling scenario, on `date`.

    Returns the winner (hourly native setpoints, its day's totals), the injected start points' days,
    and the search's settings and history (best objective per generation, over all runs).
    """
    import cma

    sc = config.resolve()
    bounds = Bounds(sc.water_bounds_k, sc.air_bounds_k)
    seed = sc.evaluation_seed

    def objective(day: DayTotals) -> float:
        over = 0.0 if comfort_limit_pct is None else max(0.0, day.comfort_violation_pct - comfort_limit_pct)
        return day.total_cost_usd + PENALTY_USD_PER_PCT * over

    starts = _start_points(config, bounds, date)
    start_days = dict(
        zip(starts, evaluate_candidates(config, np.stack(list(starts.values())), seed, date), strict=True)
    )
    first = min(starts, key=lambda k: objective(start_days[k]))
    best_x, best_f = starts[first].copy(), objective(start_days[first])
    history = []
    label = "constrained" if comfort_limit_pct is not None else "unconstrained"
    total = settings.generations * len(settings.sigmas)
    bar = tqdm(total=total, disable=not progress, file=sys.stderr, unit="gen", desc=f"floor {label}")
    evaluations = 0
    for run, sigma in enumerate(settings.sigmas):
        options = {"bounds": [-1.0, 1.0], "seed": settings.seed + run, "verbose": -9, "maxiter": settings.generations}
        if settings.popsize is not None:
            options["popsize"] = settings.popsize
        es = cma.CMAEvolutionStrategy(np.clip(best_x, -0.999, 0.999), sigma, options)
        injected = run > 0
        while not es.stop():
            xs = es.ask()
            if not injected:  # the start points compete in the first generation
                xs[: len(starts)] = [np.clip(x, -1.0, 1.0) for x in starts.values()]
                injected = True
            fs = [objective(d) for d in evaluate_candidates(config, np.stack(xs), seed, date)]
            es.tell(xs, fs)
            i = int(np.argmin(fs))
            if fs[i] < best_f:
                best_x, best_f = np.clip(np.asarray(xs[i], np.float64), -1.0, 1.0), fs[i]
            history.append(best_f)
            bar.update(1)
            bar.set_postfix_str(f"${best_f:.2f}")
        evaluations += int(es.countevals)
    bar.close()
    water, air = to_native(best_x, bounds)
    day = evaluate_candidates(config, best_x[None], seed, date)[0]
    return {
        "kind": label,
        "comfort_limit_pct": comfort_limit_pct,
        "water_k": water.tolist(),
        "air_k": air.tolist(),
        "day": day.to_dict(),
        "objective": objective(day),
        "feasible": comfort_limit_pct is None or day.comfort_violation_pct <= comfort_limit_pct + 1e-9,
        "start_points": {k: d.to_dict() for k, d in start_days.items()},
        "settings": asdict(settings),
        "generations": len(history),
        "evaluations": evaluations,
        "history": history,
    }


def confirm_on_grid(config: EnvConfig, found: dict, date: str | None = None) -> dict:
    """The searched schedule's day at grid fidelity, beside min-action and the schedule there."""
    grid = replace(config, fidelity="grid")
    sc = grid.resolve()
    bounds = Bounds(sc.water_bounds_k, sc.air_bounds_k)
    seed, dates = sc.evaluation_seed, None if date is None else [date]
    days = {
        "searched": run_episodes(grid, hourly_policy(found["water_k"], found["air_k"], bounds), [seed], dates)[0],
        "min-action": run_episodes(grid, rule_policy("min-action", grid), [seed], dates)[0],
        "schedule": run_episodes(grid, rule_policy("schedule", grid), [seed], dates)[0],
    }
    return {k: d.to_dict() for k, d in days.items()}


DATE_SETTINGS = SearchSettings(generations=40)  # per date of a day-sampling scenario: 14 dates to search


def action_box(sc) -> dict:
    """The setpoints (K) actions -1 and +1 map onto, as searched: {"water_k": [low, high], "air_k": [low, high]}."""
    return {"water_k": list(sc.water_bounds_k), "air_k": list(sc.air_bounds_k)}


def search_dates(config: EnvConfig, every_training_date: bool = False) -> list[str]:
    """The dates a day-sampling scenario's floors are searched on: its held-out dates, then its training-day
    evaluation dates (`training_dates`) or, with `every_training_date`, every training date (what a floor
    dataset, whose episodes sample all of them, needs)."""
    sc = config.resolve()
    training = sc.training_dates() if every_training_date else training_dates(config)
    return evaluation_dates(config) + training


def _searched_dates(config: EnvConfig, path, settings: SearchSettings, grid: bool) -> dict:
    """The floors an earlier search left for `config`'s building (at `path`, else its cache's or the package's
    file), keeping only the dates searched with `settings` and, when `grid`, a held-out date only if confirmed."""
    if path is None or not path.exists():
        path = floor_path(config)
    if path is None:
        return {}
    held = set(evaluation_dates(config))
    wanted = json.loads(json.dumps(asdict(settings)))  # as a file holds them: the step sizes a list
    earlier = read_json(path, "searched floor").get("dates", {})
    return {
        d: r
        for d, r in earlier.items()
        if r["constrained"].get("settings") == wanted and not (grid and d in held and "grid" not in r["constrained"])
    }


def run_date_floor_search(config: EnvConfig, out_base, settings: SearchSettings = DATE_SETTINGS, grid: bool = True,
                          progress: bool = False, every_training_date: bool = False) -> dict:  # fmt: skip
    """The constrained floor of every date of `search_dates`, each against that date's schedule comfort; the
    held-out ones confirmed at grid fidelity when `grid`. Written like `run_floor_search`'s, with the floors
    under "dates", after each date: a search stopped part way (Ctrl-C) keeps the dates it finished, and a
    search run again takes up every date an earlier one searched with the same settings."""
    sc = config.resolve()
    held = evaluation_dates(config)
    path = floor_path(config, out_base)
    dates = _searched_dates(config, path, settings, grid)
    result = {
        "scenario": sc.name,
        "digest": scenario_digest(config),
        "measured_on": f"{sc.name}, zone fidelity, evaluation seed {sc.evaluation_seed}, per date",
        "action_box": action_box(sc),
        "dates": dates,
        "sbdata_version": __version__,
    }
    todo = [d for d in search_dates(config, every_training_date) if d not in dates]
    path.parent.mkdir(parents=True, exist_ok=True)
    for date in tqdm(todo, disable=not progress, file=sys.stderr, unit="date"):
        schedule = run_episodes(config, rule_policy("schedule", config), [sc.evaluation_seed], [date])[0]
        limit = schedule.comfort_violation_pct if sc.comfort_limit_pct is None else sc.comfort_limit_pct
        found = search_floor(config, limit, settings, False, date)
        if grid and date in held:
            found["grid"] = confirm_on_grid(config, found, date)
        dates[date] = {"schedule": schedule.to_dict(), "constrained": found}
        write_json(path, without_reward(result))
    if not todo:
        write_json(path, without_reward(result))
    return result


def run_floor_search(config: EnvConfig, out_base, settings: SearchSettings = SearchSettings(), grid: bool = True,
                     progress: bool = False) -> dict:  # fmt: skip
    """Both searched floors of `config`'s scenario (the comfort limit: the scenario's, else the schedule's day),
    confirmed at grid fidelity when `grid`; written to `out_base/floor/<scenario>-<digest>.json`. Returns what it
    wrote."""
    sc = config.resolve()
    schedule = run_episodes(config, rule_policy("schedule", config), [sc.evaluation_seed])[0]
    limit = schedule.comfort_violation_pct if sc.comfort_limit_pct is None else sc.comfort_limit_pct
    result = {
        "scenario": sc.name,
        "digest": scenario_digest(config),
        "measured_on": f"{sc.name}, zone fidelity, evaluation seed {sc.evaluation_seed}",
        "action_box": action_box(sc),
        "schedule": schedule.to_dict(),
        "unconstrained": search_floor(config, None, settings, progress),
        "constrained": search_floor(config, limit, settings, progress),
        "sbdata_version": __version__,
    }
    if grid:
        for kind in ("unconstrained", "constrained"):
            result[kind]["grid"] = confirm_on_grid(config, result[kind])
    path = floor_path(config, out_base)
    path.parent.mkdir(parents=True, exist_ok=True)
    write_json(path, without_reward(result))
    return result
