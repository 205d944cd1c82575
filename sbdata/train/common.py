"""What every trainer shares: run directories, metric lines, the evaluation protocol and the floor."""

from __future__ import annotations

import json
import logging
from dataclasses import asdict
from pathlib import Path

import numpy as np

from sbdata.env import ENV_DISCOUNT, EnvConfig, make_config
from sbdata.evaluate import DayTotals, run_episodes
from sbdata.policies import make_policy


class TrainingError(ValueError):
    """A bad training config, run directory or checkpoint; the message names it."""


def check_config(cfg, whole_numbers: tuple[str, ...]) -> None:
    """The checks every trainer config shares: the discount coupling, gamma, and counts >= 1."""
    if cfg.env_discount not in ("coupled", "ignore"):
        raise TrainingError(f"env_discount must be 'coupled' or 'ignore', got {cfg.env_discount!r}")
    if not 0.0 < cfg.gamma <= 1.0:
        raise TrainingError(f"gamma must be in (0, 1], got {cfg.gamma}")
    for name in whole_numbers:
        v = getattr(cfg, name)
        if isinstance(v, bool) or not isinstance(v, int) or v < 1:
            raise TrainingError(f"{name} must be a whole number >= 1, got {v!r}")


def effective_gamma(gamma: float, env_discount: str) -> float:
    """The discount in the TD target: gamma x the env's 0.9 when coupled (sbsim + TF-Agents), else gamma."""
    return gamma * (ENV_DISCOUNT if env_discount == "coupled" else 1.0)


def quiet_d3rlpy() -> None:
    """Import d3rlpy with its per-buffer INFO logging muted."""
    import d3rlpy  # noqa: F401
    import structlog

    structlog.configure(wrapper_class=structlog.make_filtering_bound_logger(logging.WARNING))


def set_threads(n: int) -> None:
    import torch

    torch.set_num_threads(n)


def eval_config(scenario: str, env: dict) -> EnvConfig:
    return make_config(scenario=scenario, **env)


def evaluate_actor(config: EnvConfig, act, seed: int) -> DayTotals:
    """One deterministic evaluation day: `act(obs (B, F)) -> actions (B, 2)`."""
    return run_episodes(config, lambda obs, t: np.asarray(act(obs), np.float64), [seed])[0]


def reference_days(run: RunDir, config: EnvConfig, seed: int) -> dict:
    """The scenario's floor (min-action) and schedule days on the evaluation seed, measured once per run
    directory (`reference.json`)."""
    path = run.path / "reference.json"
    if path.exists():
        return json.loads(path.read_text())
    from sbdata.floor import utc_offset_hours
    from sbdata.policies import Bounds

    sc = config.resolve()
    bounds = Bounds(sc.water_bounds_k, sc.air_bounds_k)
    floor = run_episodes(config, make_policy("min-action", bounds), [seed])[0]
    sched = run_episodes(config, make_policy("schedule", bounds, utc_offset_h=utc_offset_hours(sc.start_utc)), [seed])[
        0
    ]
    reference = {"floor": floor.to_dict(), "schedule": sched.to_dict()}
    path.write_text(json.dumps(reference, indent=2) + "\n")
    return reference


def eval_record(day: DayTotals, reference: dict) -> dict:
    """An evaluation's metrics with the gap to the floor and the normalised score (0 schedule, 100 floor)."""
    floor = reference["floor"]["total_cost_usd"]
    sched = reference["schedule"]["total_cost_usd"]
    span = sched - floor
    return {
        **{k: v for k, v in day.to_dict().items() if k not in ("seed", "steps")},
        "gap_to_floor_usd": day.total_cost_usd - floor,
        "gap_to_floor_pct": 100.0 * (day.total_cost_usd - floor) / floor,
        "normalised_score": 100.0 * (sched - day.total_cost_usd) / span if span else float("nan"),
    }


class RunDir:
    """A run directory: config.json, metrics.jsonl, checkpoint/, summary.json."""

    def __init__(self, path: str | Path, config: dict) -> None:
        self.path = Path(path)
        self.config = config
        self.path.mkdir(parents=True, exist_ok=True)
        saved = self.path / "config.json"
        if saved.exists():
            old = json.loads(saved.read_text())
            if old != json.loads(json.dumps(config)):
                diff = sorted(k for k in set(old) | set(config) if old.get(k) != json.loads(json.dumps(config)).get(k))
                raise TrainingError(f"run directory {self.path} holds a run with another config (differs in {diff})")
        else:
            saved.write_text(json.dumps(config, indent=2, sort_keys=True) + "\n")

    @property
    def metrics_path(self) -> Path:
        return self.path / "metrics.jsonl"

    @property
    def checkpoint(self) -> Path:
        return self.path / "checkpoint"

    def metrics(self) -> list[dict]:
        if not self.metrics_path.exists():
            return []
        return [json.loads(line) for line in self.metrics_path.read_text().splitlines() if line.strip()]

    def keep_metrics(self, upto_iteration: int) -> None:
        """Drop metric lines after `upto_iteration` (those of iterations a resume redoes)."""
        kept = [m for m in self.metrics() if m["iteration"] <= upto_iteration]
        self.metrics_path.write_text("".join(json.dumps(m, sort_keys=True) + "\n" for m in kept))

    def log(self, record: dict) -> None:
        with self.metrics_path.open("a") as f:
            f.write(json.dumps(record, sort_keys=True) + "\n")

    def write_summary(self, summary: dict) -> None:
        (self.path / "summary.json").write_text(json.dumps(summary, indent=2, sort_keys=True) + "\n")


def converged(evals: list[dict], k: int) -> dict:
    """Mean of the last `k` evaluations (cost split, CO2, comfort, return, gap), with k stated."""
    if not evals:
        return {}
    last = evals[-k:]
    keys = (
        "total_cost_usd",
        "electricity_cost_usd",
        "gas_cost_usd",
        "co2_kg",
        "comfort_violation_pct",
        "episode_return",
        "gap_to_floor_usd",
        "gap_to_floor_pct",
        "normalised_score",
    )
    return {"last_k": len(last), **{k_: float(np.mean([e[k_] for e in last])) for k_ in keys}}


def asdict_json(obj) -> dict:
    return json.loads(json.dumps(asdict(obj)))


def mean_losses(losses: list[dict]) -> dict:
    """Mean of each loss over the updates that reported it (TD3+BC updates its actor every other step)."""
    keys = sorted({k for loss in losses for k in loss})
    return {k: float(np.mean([loss[k] for loss in losses if k in loss])) for k in keys}
