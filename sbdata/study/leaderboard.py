"""A study's records merged into leaderboard entries, checked against the JSON schemas in `eval/`.

Records of one method, scenario and grid point are merged over seeds: mean and 95% t-interval of the
converged cost (and its electricity/gas split), CO2, comfort, gap to the floor and normalised score
(0 = random, 100 = floor). A record that fails `eval/record.schema.json`, or was made in another
environment than the others of its scenario, is reported and left out, never merged.
"""

from __future__ import annotations

import json
from collections import defaultdict
from pathlib import Path

import jsonschema

from sbdata.intervals import interval
from sbdata.jsonfiles import read_json
from sbdata.provenance import normalised_score
from sbdata.shipped import shipped

SCHEMA_DIR = shipped("eval")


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


def load_schema(name: str) -> dict:
    return json.loads((SCHEMA_DIR / name).read_text())


def load_records(results: Path, extra: list[Path] = ()) -> tuple[list[dict], list[str]]:
    """Valid records of `results/records` and of the `extra` record files, and one line per rejected file."""
    schema = load_schema("record.schema.json")
    good, rejected, seen = [], [], {}
    extra = [Path(p) for p in extra]
    for path in sorted((results / "records").glob("*.json")) + extra:
        if path.name.endswith(".failed.json"):
            rejected.append(f"{path.name}: the run failed ({read_json(path, 'failed run record').get('error', '?')})")
            continue
        try:
            record = read_json(path, "run record")
            jsonschema.validate(record, schema)
        except (ValueError, jsonschema.ValidationError) as exc:
            if path in extra:  # asked for by name: an error, not a footnote
                raise ValueError(f"record {path} cannot be added: {getattr(exc, 'message', exc)}") from exc
            rejected.append(f"{path.name}: {getattr(exc, 'message', exc)}")
            continue
        run_id = record["run"]["run_id"]
        if run_id in seen:
            if path in extra:
                raise ValueError(f"record {path} is run {run_id}, which {seen[run_id]} already holds")
            rejected.append(f"{path.name}: a second record of run {run_id} (the first: {seen[run_id]})")
            continue
        seen[run_id] = path
        good.append(record)
    return one_environment(good, rejected)


def current_environment(record: dict) -> str | None:
    """The digest of the environment this sbdata gives the record's run (None if it cannot be rebuilt)."""
    from sbdata.provenance import environment_digest, eval_config
    from sbdata.study.spec import RunSpec

    run = record["run"]
    try:
        if record.get("kind") == "evaluation":
            env = run["env"]
        else:
            env = RunSpec(**{k: v for k, v in run.items() if k != "run_id"}).env_settings()[0]
        return environment_digest(eval_config(run["scenario"], env))
    except (TypeError, ValueError):
        return None


def one_environment(records: list[dict], rejected: list[str]) -> tuple[list[dict], list[str]]:
    """Per scenario, the records of one environment: where some were made in the environment this sbdata
    gives their runs, the others (made on settings, a reward or a zone network since changed, or before
    records named their environment) are rejected; records that all share an older environment are kept."""
    by_scenario = defaultdict(list)
    for r in records:
        by_scenario[r["run"]["scenario"]].append(r)
    good = []
    for scenario, group in by_scenario.items():
        now = [current_environment(r) for r in group]
        current = [r for r, d in zip(group, now, strict=True) if d is not None and r.get("environment") == d]
        if not current and len({r.get("environment") for r in group}) == 1:
            good += group  # one older environment throughout: an old study, reported as it was
            continue
        for r in group:
            if r in current:
                good.append(r)
            else:
                made = r.get("environment") or "one no record named"
                rejected.append(
                    f"{r['run']['run_id']}: made in another environment of {scenario} ({made}) than the other "
                    "records' or this sbdata's; report it on its own"
                )
    return good, rejected


def env_label(scenario: str, env: dict, version: str = "") -> str:
    """What a record's numbers were measured on: fidelity, reset field (or uncalibrated) and plan scale.

    Records of sbdata 0.1 (`version`) ran on the conditioned reset field, the only one it had."""
    from dataclasses import fields

    from sbdata.env import EnvConfig, make_config

    if version.startswith("0.1.") and "reset" not in env:
        env = {**env, "reset": "conditioned"}
    names = {f.name for f in fields(EnvConfig)}
    try:
        cfg = make_config(scenario=scenario, **{k: v for k, v in env.items() if k in names and k != "scenario"})
        sc = cfg.resolve()
    except ValueError:
        return "unknown env"
    building = f"{sc.reset} reset" if sc.calibrated else f"uncalibrated, uniform {sc.uniform_reset_k:g} K"
    scale = "" if sc.plan_scale == 1.0 else f", plan scale {sc.plan_scale:g}"
    return f"{cfg.fidelity} fidelity, {building}{scale}"


OWN_BOX_REFERENCE = "min-action (no floor stored for this box)"  # the reference row of a box without a floor


def box_label(params: dict) -> str:
    """', water 310-365 K, air 280-300 K' for a run whose action box is not its scenario's ('' otherwise)."""
    bounds = [(name, params.get(f"{name}_bounds_k")) for name in ("water", "air")]
    return "".join(f", {name} {b[0]:g}–{b[1]:g} K" for name, b in bounds if b)


def _measured_on(record: dict) -> str:
    """What a record's numbers were measured on, its own action box included."""
    run = record["run"]
    return env_label(run["scenario"], run["env"], record["sbdata_version"]) + box_label(run["params"])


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
        identity = run["run_id"] if r.get("kind") == "evaluation" else [run["method"], run["algorithm"], run["params"]]
        # the environment digest too: records of one method on another reward or zone network are not pooled
        key = json.dumps([r.get("kind", "study"), identity, run["scenario"], run["env"], r.get("environment")],
                         sort_keys=True)  # fmt: skip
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
            "environment": rs[0].get("environment"),
            "mix": run["params"].get("buffer", run["params"].get("dataset")),
            "effective_gamma": rs[0].get("effective_gamma"),
            "seeds": sorted(r["run"]["seed"] for r in rs),
            "budget": run["budget"],
            "converged_last_k": conv[0].get("last_k"),
            "converged_seeds": (
                sum(_is_converged(r) for r in rs) if all("convergence" in r["summary"] for r in rs) else None
            ),
            "measured_on": _measured_on(rs[0]),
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
        if all("training_days_total_cost_usd" in c for c in conv):
            entry["training_total_cost_usd"] = interval([c["training_days_total_cost_usd"] for c in conv])
        if entry["kind"] == "evaluation":
            entry["policy"] = rs[0]["policy"]
            entry["held_out_total_cost_usd"] = rs[0]["summary"]["held_out"]["total_cost_usd"]
            if "training_days" in rs[0]["summary"]:
                entry["training_total_cost_usd"] = rs[0]["summary"]["training_days"]["total_cost_usd"]
            entry["converged_seeds"] = None  # an evaluated agent is not trained here
        entries.append(entry)
        where = (run["scenario"], entry["measured_on"])
        if not {"water_bounds_k", "air_bounds_k"} & set(run["params"]):  # the floor of the scenario's own action space
            baselines[where] = (s0["floor_usd"], s0["schedule_usd"], s0.get("random_usd"), s0.get("floor_policy"))
    own_boxes = set()
    for rs in groups.values():
        s0 = rs[0]["summary"]
        where = (rs[0]["run"]["scenario"], _measured_on(rs[0]))
        baselines.setdefault(where, (s0["floor_usd"], s0["schedule_usd"], s0.get("random_usd"), s0.get("floor_policy")))
        if box_label(rs[0]["run"]["params"]):
            own_boxes.add(where)
    for (scenario, measured_on), (floor, sched, random, floor_policy) in sorted(baselines.items()):
        # Where a run's own box has no stored floor (`sbdata.floor_store` keys floors by the bounds), the reference
        # is min-action there, which a policy can beat, so it is not called a floor.
        floor_name = f"floor ({floor_policy or 'min-action'})"
        if (scenario, measured_on) in own_boxes and floor_policy in (None, "min-action"):
            floor_name = OWN_BOX_REFERENCE
        rows = (("schedule", sched), (floor_name, floor), ("random", random))
        for name, cost in rows:
            if cost is not None:
                entries.append(
                    {
                        "method": name,
                        "scenario": scenario,
                        "algorithm": "rule",
                        "deterministic_cost_usd": cost,
                        "measured_on": measured_on,
                    }
                )
    return sorted(
        entries,
        key=lambda e: (
            e["scenario"],
            e["measured_on"],
            e.get("total_cost_usd", {}).get("mean", e.get("deterministic_cost_usd")),
        ),
    )
