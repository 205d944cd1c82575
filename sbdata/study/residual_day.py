"""`sbdata study residual MODEL`: a trained SAC model's evaluation day beside the floor's (`sbdata.study.residual`).

MODEL is a run's `final.d3` (its run folder's `config.json` names the scenario and env), a run folder holding
both, or a policy folder with a `card.json` (checked against its sha256 first; the card's config names them).
The day runs four times on the scenario's evaluation seed: the deterministic action (the tanh of the policy's
mean), the floor's (the searched floor where one was searched for the building and bounds, else min-action,
as every record's reference), and each with one dimension the floor's and the other the policy's, closed loop
(the policy acts on the states it meets). The stochastic policy is sampled `samples` times at each state of the
deterministic day, from a seeded torch generator.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from sbdata.policies.rules import TIME_ZONE
from sbdata.provenance import eval_config, floor_policy_name, rule_policy
from sbdata.rollout import run_episodes
from sbdata.sim.inputs.clock import local_fields
from sbdata.study import residual


class ResidualError(ValueError):
    """A model or setting the diagnostic cannot take; the message names it."""


def model_setup(path: str | Path) -> tuple[Path, dict, str]:
    """The checkpoint of MODEL, the config that trained it (scenario, env) and what kind it is."""
    path = Path(path)
    if (path / "card.json").is_file():
        from sbdata.policies.sac import read_card

        card, checkpoint = read_card(path)
        return checkpoint, card.get("config", {}), "policy-dir"
    if path.is_dir():
        path = path / "final.d3"
    if not path.is_file():
        raise ResidualError(f"{path} is not a d3rlpy checkpoint, a run folder with final.d3 or a policy folder")
    config_path = path.parent / "config.json"
    config = json.loads(config_path.read_text()) if config_path.is_file() else {}
    return path, config, "d3"


def load_model(path: str | Path, device: str = "cpu"):
    """The d3rlpy algorithm of MODEL (a policy folder's checkpoint after its sha256 matched its card)."""
    path = Path(path)
    if (path / "card.json").is_file():
        from sbdata.policies.sac import load_checkpoint

        return load_checkpoint(path, device=device)
    from sbdata.d3rlpy_support import import_d3rlpy

    checkpoint, _, _ = model_setup(path)
    return import_d3rlpy().load_learnable(str(checkpoint), device=device)


def diagnose_day(config, act, sample=None, samples: int = 32, threshold: float = residual.THRESHOLD) -> dict:
    """The diagnosis of `act(obs (B, F)) -> actions (B, 2)` on `config`'s evaluation day (`residual.summarise`,
    with the per-step rows and the four days' totals). `sample(obs)`: one stochastic action per row, or None."""
    sc = config.resolve()
    if sc.sample_days:
        raise ResidualError(f"{sc.name} samples its days; the diagnostic runs one-day scenarios only")
    seed = sc.evaluation_seed
    floor_name = floor_policy_name(config)
    floor = rule_policy(floor_name, config)
    record = {"obs": [], "t": [], "action": []}

    def recorded(obs, t):
        a = np.asarray(act(obs), np.float64)
        record["obs"].append(np.asarray(obs, np.float64)[0].copy())
        record["t"].append(float(np.asarray(t)[0]))
        record["action"].append(a[0].copy())
        return a

    def swapped(keep: int):  # the policy's dimension `keep`, the floor's other one
        def policy(obs, t):
            a = np.asarray(act(obs), np.float64).copy()
            f = np.asarray(floor(obs, t), np.float64)
            a[:, 1 - keep] = f[:, 1 - keep]
            return a

        return policy

    days = {
        "policy": run_episodes(config, recorded, [seed])[0],
        "floor": run_episodes(config, floor, [seed])[0],
        "policy_water_floor_air": run_episodes(config, swapped(0), [seed])[0],
        "floor_water_policy_air": run_episodes(config, swapped(1), [seed])[0],
    }
    obs = np.stack(record["obs"])
    t = np.asarray(record["t"])
    actions = np.stack(record["action"])
    floor_actions = np.asarray(floor(obs, t), np.float64)
    hours = np.asarray(local_fields(t, TIME_ZONE)["hour"], int)
    drawn = None
    if sample is not None and samples > 0:
        drawn = np.asarray(sample(np.repeat(obs, samples, axis=0)), np.float64).reshape(len(obs), samples, 2)
    costs = {k: d.total_cost_usd for k, d in days.items()}
    summary = residual.summarise(actions, floor_actions, drawn, hours, sc.water_bounds_k, sc.air_bounds_k, costs,
                                 threshold)  # fmt: skip
    return {
        "scenario": sc.name,
        "physics": sc.physics,
        "reset": sc.reset,
        "evaluation_seed": seed,
        "floor_policy": floor_name,
        "days": {k: d.to_dict() for k, d in days.items()},
        "summary": summary,
        "per_step": residual.per_step(
            actions, floor_actions, hours, t, sc.water_bounds_k, sc.air_bounds_k, drawn, threshold
        ),  # fmt: skip
    }


def diagnose(
    model: str | Path,
    scenario: str | None = None,
    env: dict | None = None,
    samples: int = 32,
    seed: int = 0,
    device: str = "cpu",
) -> dict:
    """`diagnose_day` for MODEL in the scenario and env it trained in (`scenario` and the keys of `env` override
    them), sampling its stochastic policy `samples` times a step from torch generator seed `seed`."""
    from sbdata.policies.sac import seeded_sampler

    _, trained, kind = model_setup(model)
    name = scenario or trained.get("scenario")
    if name is None:
        raise ResidualError(f"{model}: no config.json beside it names its scenario; give --scenario")
    settings = {**trained.get("env", {}), **(env or {})}
    config = eval_config(name, settings)
    algo = load_model(model, device=device)
    shape = tuple(getattr(algo, "observation_shape", None) or ())
    out = diagnose_day(
        config,
        lambda obs: np.asarray(algo.predict(np.asarray(obs, np.float32)), np.float64),
        seeded_sampler(algo, seed),
        samples,
    )
    return {"model": str(model), "model_kind": kind, "observation_shape": list(shape), "env": settings,
            "sample_seed": seed, **out}  # fmt: skip
