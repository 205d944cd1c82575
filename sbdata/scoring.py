"""`sbdata evaluate POLICY`: score any agent on a scenario's evaluation day and on held-out days.

The agent runs deterministically (as loaded by `sbdata.agents`) on the scenario's evaluation day
(occupancy seed `evaluation_seed`, the day every trainer is scored on) and on `HELD_OUT` more
occupancy seeds of the same day, which no dataset recipe uses (`sbdata.scenarios.held_out_seeds`). Every day is
scored against its own reference days (`sbdata.provenance`: floor, schedule, random on that seed).
The result is a record that validates against `eval/record.schema.json` (kind "evaluation") and
that `sbdata study report --add` merges into a leaderboard beside study results.
"""

from __future__ import annotations

import hashlib
import json
import sys
from dataclasses import asdict

import jsonschema
from tqdm import tqdm

import sbdata
from sbdata.agents import Agent, checked_actions
from sbdata.env import EnvConfig
from sbdata.intervals import interval
from sbdata.provenance import environment_digest, evaluation_dates, reference_days, scored, training_dates
from sbdata.rollout import run_episodes
from sbdata.scenarios import held_out_seeds
from sbdata.shipped import shipped

HELD_OUT = 10
# EnvConfig fields newer than the first evaluation records (left out of evaluation ids when unset)
ADDED_LATER = ("reward_max_electricity_w", "weather_csv", "zone_modes", "zone_model")
SCHEMA = shipped("eval") / "record.schema.json"


def evaluate_agent(agent: Agent, config: EnvConfig, n_held_out: int = HELD_OUT, progress: bool = False) -> dict:
    """The agent's record: evaluation-day and held-out metrics, each against its own reference days.

    For a day-sampling scenario the held-out days are its held-out dates (evaluation seed's occupants),
    the "evaluation day" their mean, and the record also carries the training dates' days."""
    scenario = config.resolve()
    held_dates = evaluation_dates(config)
    if held_dates is None:
        seeds, dates = [scenario.evaluation_seed, *held_out_seeds(n_held_out)], None
    else:
        train = training_dates(config)
        dates = held_dates + train
        seeds = [scenario.evaluation_seed] * len(dates)
    step = {"k": 0}

    def policy(obs, t_utc):
        step["k"] += 1
        return checked_actions(agent.spec, agent.act(obs, t_utc), len(obs), step["k"] - 1)

    if progress:
        print(f"running {agent.spec} on {len(seeds)} days ({measured_on(config)})...", file=sys.stderr)
    days = run_episodes(config, policy, seeds, dates)
    references = [
        reference_days(config, day.seed, day.date)
        for day in tqdm(days, disable=not progress, file=sys.stderr, unit="day", desc="reference days")
    ]
    scored_days = [
        {**scored(day.to_dict(), ref), "seed": day.seed, "floor_usd": ref["floor"]["total_cost_usd"]}
        for day, ref in zip(days, references, strict=True)
    ]
    training = None
    if held_dates is None:
        evaluation_day, held = scored_days[0], scored_days[1:]
        reference = references[0]
    else:
        n = len(held_dates)
        held, training = scored_days[:n], scored_days[n:]
        reference = {k: mean_day_dicts([r[k] for r in references[:n]]) for k in ("floor", "schedule", "random")}
        reference["floor_policy"] = references[0]["floor_policy"]
        evaluation_day = {**scored(mean_day_dicts(held), reference), "dates": held_dates}
    # an EnvConfig field added later is left out at its default, so evaluation ids stay what they were
    env = {k: v for k, v in asdict(config).items() if k != "scenario" and not (k in ADDED_LATER and v is None)}
    # a replay weather file by its bytes, so an edited file is another evaluation (unset: ids as they were)
    named = env if config.weather_csv is None else {**env, "weather_csv": scenario.weather_key()}
    identity = json.dumps([agent.spec, agent.sha256, scenario.name, named, n_held_out], sort_keys=True, default=str)
    record = {
        "kind": "evaluation",
        "run": {
            "run_id": f"eval-{_slug(agent.name)}-{scenario.name}-{hashlib.sha256(identity.encode()).hexdigest()[:10]}",
            "method": agent.name,
            "algorithm": agent.kind,
            "scenario": scenario.name,
            "seed": 0,
            "params": {},
            "env": json.loads(json.dumps(env)),
            "budget": {},
        },
        "status": "ok",
        "environment": environment_digest(config),
        "policy": {"spec": agent.spec, "kind": agent.kind, "path": agent.path, "sha256": agent.sha256},
        "summary": {
            "converged": {"last_k": 1, **evaluation_day},  # the evaluation day: an evaluated agent has no curve
            "best": evaluation_day,
            "last": evaluation_day,
            "evaluation_day": evaluation_day,
            "held_out": _days(held),
            **({} if training is None else {"training_days": _days(training)}),
            "floor_usd": reference["floor"]["total_cost_usd"],
            "schedule_usd": reference["schedule"]["total_cost_usd"],
            "random_usd": reference["random"]["total_cost_usd"],
            "floor_policy": reference["floor_policy"],
            "measured_on": measured_on(config),
        },
        "sbdata_version": sbdata.__version__,
    }
    jsonschema.validate(record, json.loads(SCHEMA.read_text()))
    return record


def _days(days: list[dict]) -> dict:
    """Per-day records with the intervals of their cost, comfort and gap (and their dates, when they have)."""
    out = {
        "seeds": [d["seed"] for d in days],
        "days": days,
        "total_cost_usd": interval([d["total_cost_usd"] for d in days]),
        "comfort_violation_pct": interval([d["comfort_violation_pct"] for d in days]),
        "gap_to_floor_pct": interval([d["gap_to_floor_pct"] for d in days]),
    }
    if days and "date" in days[0]:
        out["dates"] = [d["date"] for d in days]
    return out


def mean_day_dicts(rows: list[dict]) -> dict:
    """The field-wise mean of day dicts (numbers only)."""
    import numpy as np

    return {
        k: float(np.mean([r[k] for r in rows]))
        for k, v in rows[0].items()
        if isinstance(v, int | float) and k != "seed"
    }


def measured_on(config: EnvConfig) -> str:
    """What a number was measured on: scenario, fidelity, physics, calibration and action bounds."""
    sc = config.resolve()
    (w0, w1), calibration = sc.water_bounds_k, "calibrated" if sc.calibrated else "uncalibrated"
    return (
        f"{sc.name} ({sc.start_local}, {sc.days} day(s)), {config.fidelity} fidelity, {sc.physics} physics, "
        f"{calibration}, water {w0:g}-{w1:g} K, {config.observation} observations"
    )


def _slug(name: str) -> str:
    return "".join(c if c.isalnum() or c in "-_" else "-" for c in name).strip("-") or "agent"


def _training_line(t: dict) -> str:
    cost, gap = t["total_cost_usd"]["mean"], t["gap_to_floor_pct"]["mean"]
    return f"training days ({_held_label(t)}): ${cost:.2f}, gap to each day's floor {gap:+.2f}%"


def _day_label(d: dict) -> str:
    if "dates" in d:
        return f"mean of the {len(d['dates'])} held-out dates (occupancy seed 17321)"
    return f"evaluation day (occupancy seed {d['seed']})"


def _held_label(h: dict) -> str:
    if "dates" in h:
        return f"{len(h['dates'])} dates, {h['dates'][0]} to {h['dates'][-1]}"
    return f"{len(h['seeds'])} occupancy seeds from {h['seeds'][0]}"


def format_record(record: dict) -> str:
    """The record as lines of text: the evaluation day's cost split, comfort and gap, then the held-out days."""
    s = record["summary"]
    d = s["evaluation_day"]
    h = s["held_out"]
    cost = h["total_cost_usd"]
    ci = f" ± {cost['ci95']:.2f}" if cost["ci95"] is not None else ""
    score = "n/a" if d["normalised_score"] is None else f"{d['normalised_score']:.1f}"
    warning = []
    if min(s["schedule_usd"], s["random_usd"]) < s["floor_usd"]:
        warning = [
            f"warning: the floor here ({s['floor_policy']}) is not the cheapest policy (the schedule or random actions "
            "cost less): search one with `sbdata floor-search` before reading gaps and scores"
        ]
    return "\n".join(
        warning
        + [
            f"agent {record['policy']['spec']} ({record['policy']['kind']}), measured on {s['measured_on']}",
            f"{_day_label(d)}: ${d['total_cost_usd']:.2f} = electricity "
            f"${d['electricity_cost_usd']:.2f} (fans ${d['fans_cost_usd']:.2f}, AHU ${d['ahu_thermal_cost_usd']:.2f}, "
            f"pump ${d['pump_cost_usd']:.2f}) + gas ${d['gas_cost_usd']:.2f}; {d['co2_kg']:.1f} kg CO2; "
            f"comfort violations {d['comfort_violation_pct']:.1f}% of occupied zone-steps",
            f"  floor ({s['floor_policy']}) ${s['floor_usd']:.2f}, schedule ${s['schedule_usd']:.2f}, "
            f"random ${s['random_usd']:.2f} "
            f"(same day): gap to floor {d['gap_to_floor_usd']:+.2f} USD ({d['gap_to_floor_pct']:+.2f}%), "
            f"normalised score {score} (0 random, 100 floor)",
            f"held-out days ({_held_label(h)}): ${cost['mean']:.2f}{ci} "
            f"(mean ± 95% CI), gap to each day's floor {h['gap_to_floor_pct']['mean']:+.2f}%, "
            f"comfort {h['comfort_violation_pct']['mean']:.1f}%",
        ]
        + ([_training_line(s["training_days"])] if "training_days" in s else [])
    )
