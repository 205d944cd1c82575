"""`sbdata evaluate POLICY`: score any agent on a scenario's evaluation day and on held-out days.

The agent runs deterministically (as loaded by `sbdata.agents`) on the scenario's evaluation day
(occupancy seed `evaluation_seed`, the day every trainer is scored on) and on `HELD_OUT` more
occupancy seeds of the same day, which no dataset recipe uses (`sbdata.scenarios.held_out_seeds`). Every day is
scored against its own reference days (`sbdata.references`: floor, schedule, random on that seed).
The result is a record that validates against `eval/record.schema.json` (kind "evaluation") and
that `sbdata study report --add` merges into a leaderboard beside study results.
"""

from __future__ import annotations

import hashlib
import json
import sys
from dataclasses import asdict
from pathlib import Path

import jsonschema
from tqdm import tqdm

import sbdata
from sbdata.agents import Agent, checked_actions
from sbdata.env import EnvConfig
from sbdata.evaluate import run_episodes
from sbdata.intervals import interval
from sbdata.references import reference_days, scored
from sbdata.scenarios import held_out_seeds

HELD_OUT = 10
SCHEMA = Path(__file__).resolve().parents[1] / "eval" / "record.schema.json"


def evaluate_agent(agent: Agent, config: EnvConfig, n_held_out: int = HELD_OUT, progress: bool = False) -> dict:
    """The agent's record: evaluation-day and held-out metrics, each against its own reference days."""
    scenario = config.resolve()
    seeds = [scenario.evaluation_seed, *held_out_seeds(n_held_out)]
    step = {"k": 0}

    def policy(obs, t_utc):
        step["k"] += 1
        return checked_actions(agent.spec, agent.act(obs, t_utc), len(obs), step["k"] - 1)

    if progress:
        print(f"running {agent.spec} on {len(seeds)} days ({measured_on(config)})...", file=sys.stderr)
    days = run_episodes(config, policy, seeds)
    references = [
        reference_days(config, day.seed)
        for day in tqdm(days, disable=not progress, file=sys.stderr, unit="day", desc="reference days")
    ]
    scored_days = [
        {**scored(day.to_dict(), ref), "seed": day.seed, "floor_usd": ref["floor"]["total_cost_usd"]}
        for day, ref in zip(days, references, strict=True)
    ]
    evaluation_day, held = scored_days[0], scored_days[1:]
    reference = references[0]
    env = {k: v for k, v in asdict(config).items() if k != "scenario"}
    identity = json.dumps([agent.spec, agent.sha256, scenario.name, env, n_held_out], sort_keys=True, default=str)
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
        "policy": {"spec": agent.spec, "kind": agent.kind, "path": agent.path, "sha256": agent.sha256},
        "summary": {
            "converged": {"last_k": 1, **evaluation_day},  # the evaluation day: an evaluated agent has no curve
            "best": evaluation_day,
            "last": evaluation_day,
            "evaluation_day": evaluation_day,
            "held_out": {
                "seeds": [d["seed"] for d in held],
                "days": held,
                "total_cost_usd": interval([d["total_cost_usd"] for d in held]),
                "comfort_violation_pct": interval([d["comfort_violation_pct"] for d in held]),
                "gap_to_floor_pct": interval([d["gap_to_floor_pct"] for d in held]),
            },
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
            f"evaluation day (occupancy seed {d['seed']}): ${d['total_cost_usd']:.2f} = electricity "
            f"${d['electricity_cost_usd']:.2f} (fans ${d['fans_cost_usd']:.2f}, AHU ${d['ahu_thermal_cost_usd']:.2f}, "
            f"pump ${d['pump_cost_usd']:.2f}) + gas ${d['gas_cost_usd']:.2f}; {d['co2_kg']:.1f} kg CO2; "
            f"comfort violations {d['comfort_violation_pct']:.1f}% of occupied zone-steps",
            f"  floor ({s['floor_policy']}) ${s['floor_usd']:.2f}, schedule ${s['schedule_usd']:.2f}, "
            f"random ${s['random_usd']:.2f} "
            f"(same day): gap to floor {d['gap_to_floor_usd']:+.2f} USD ({d['gap_to_floor_pct']:+.2f}%), "
            f"normalised score {score} (0 random, 100 floor)",
            f"held-out days ({len(h['seeds'])} occupancy seeds from {h['seeds'][0]}): ${cost['mean']:.2f}{ci} "
            f"(mean ± 95% CI), gap to each day's floor {h['gap_to_floor_pct']['mean']:+.2f}%, "
            f"comfort {h['comfort_violation_pct']['mean']:.1f}%",
        ]
    )
