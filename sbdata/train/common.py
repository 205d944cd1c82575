"""What every trainer shares: run directories, metric lines, the evaluation protocol and the floor."""

from __future__ import annotations

import json
from dataclasses import asdict
from pathlib import Path

import numpy as np

from sbdata import provenance
from sbdata.argtypes import SEED_MAX, is_whole
from sbdata.env_config import ENV_DISCOUNT, EnvConfig
from sbdata.jsonfiles import read_json, read_jsonl, write_json, write_text_atomic
from sbdata.provenance import measure_references, same_references
from sbdata.rollout import run_episodes


class TrainingError(ValueError):
    """A bad training config, run directory or checkpoint; the message names it."""


class TrainingInterrupted(KeyboardInterrupt):
    """Ctrl-C during training; the message says what was kept and how to resume."""


def check_config(cfg, whole_numbers: tuple[str, ...]) -> None:
    """The checks every trainer config shares: the discount coupling, gamma, counts >= 1 and the seed."""
    if cfg.env_discount not in ("coupled", "ignore"):
        raise TrainingError(f"env_discount must be 'coupled' or 'ignore', got {cfg.env_discount!r}")
    if isinstance(cfg.gamma, bool) or not isinstance(cfg.gamma, int | float) or not 0.0 < cfg.gamma <= 1.0:
        raise TrainingError(f"gamma must be a number in (0, 1], got {cfg.gamma!r}")
    if not isinstance(cfg.env, dict):
        raise TrainingError(f"env must be a table of environment keywords, got {cfg.env!r}")
    for name in whole_numbers:
        v = getattr(cfg, name)
        if not is_whole(v, 1):
            raise TrainingError(f"{name} must be a whole number >= 1, got {v!r}")
    if not is_whole(cfg.seed, 0, SEED_MAX):
        raise TrainingError(f"seed must be a whole number in [0, 2**32 - 1], got {cfg.seed!r}")
    for name in CONFIG_ADDED_LATER:
        if not isinstance(getattr(cfg, name), bool):
            raise TrainingError(f"{name} must be true or false, got {getattr(cfg, name)!r}")


def effective_gamma(gamma: float, env_discount: str) -> float:
    """The discount in the TD target: gamma x the env's 0.9 when coupled (sbsim + TF-Agents), else gamma."""
    return gamma * (ENV_DISCOUNT if env_discount == "coupled" else 1.0)


def set_threads(n: int) -> None:
    import torch

    torch.set_num_threads(n)


def evaluate_actor(config: EnvConfig, act, seed: int) -> dict:
    """The deterministic policy `act(obs (B, F)) -> actions (B, 2)` on the evaluation day (a day's totals),
    or, for a day-sampling scenario, on every held-out date (their mean; the training-day mean, over
    `provenance.training_dates`, under "training_days")."""
    policy = lambda obs, t: np.asarray(act(obs), np.float64)  # noqa: E731
    dates = provenance.evaluation_dates(config)
    if dates is None:
        return run_episodes(config, policy, [seed])[0].to_dict()
    held = provenance.mean_day(run_episodes(config, policy, [seed] * len(dates), dates))
    train = provenance.training_dates(config)
    return {**held, "training_days": provenance.mean_day(run_episodes(config, policy, [seed] * len(train), train))}


def reference_days(run: RunDir, config: EnvConfig, seed: int) -> dict:
    """`measure_references`, measured once per run directory (`reference.json`). A directory written
    before runs recorded their environment is checked here: its stored references must be what this env
    measures (a scenario or reward changed since refuses it), and then it is stamped with the environment."""
    path = run.path / "reference.json"
    stored = read_json(path, "reference days") if path.exists() else {}
    if {"floor", "schedule", "random"} <= set(stored):
        if run.unverified:
            fresh = measure_references(config, seed)
            if not same_references(stored, fresh):
                raise TrainingError(
                    f"run directory {run.path} was made in another environment than this one: its floor "
                    f"returned {stored['floor']['episode_return']:.4f} at ${stored['floor']['total_cost_usd']:.2f}, "
                    f"here {fresh['floor']['episode_return']:.4f} at ${fresh['floor']['total_cost_usd']:.2f} "
                    "(a scenario setting, the reward or the zone network changed); use a new run directory"
                )
            run.stamp()
        return stored
    reference = measure_references(config, seed)
    write_json(path, reference)
    run.stamp()
    return reference


class RunDir:
    """A run directory: config.json, reference.json, metrics.jsonl, checkpoint/, final.d3, summary.json.

    A directory holding another config is refused, unless nothing of that run was trained yet
    (no checkpoint, no metric line past iteration 0): then the new config replaces it. The config's
    "environment" (`environment_digest`) refuses a run whose scenario changed since; a directory written
    before runs recorded one is checked against its stored references (`reference_days`) and gains it.
    """

    def __init__(self, path: str | Path, config: dict) -> None:
        self.path = Path(path)
        self.config = json.loads(json.dumps(config))
        self.unverified = False  # a directory of an sbdata that recorded no environment: `reference_days` checks it
        saved = self.path / "config.json"
        if saved.exists():
            old = read_json(saved, "run config")
            if "environment" not in old and "environment" in self.config:
                self.unverified = True
                old = {**old, "environment": self.config["environment"]}
            if old != self.config:
                if self.started():
                    diff = sorted(k for k in set(old) | set(self.config) if old.get(k) != self.config.get(k))
                    raise TrainingError(
                        f"run directory {self.path} holds a run with another config (differs in {diff}); "
                        "use a new --run-dir, or delete it to start over"
                    )
                for name in ("metrics.jsonl", "reference.json", "summary.json"):
                    (self.path / name).unlink(missing_ok=True)
                write_json(saved, self.config)
                self.unverified = False
        else:
            self.path.mkdir(parents=True, exist_ok=True)
            write_json(saved, self.config)

    def stamp(self) -> None:
        """Write the config (with its environment) once the directory is known to hold this env's run."""
        if self.unverified:
            write_json(self.path / "config.json", self.config)
            self.unverified = False

    def started(self) -> bool:
        """Whether any training of this directory's run has happened (a checkpoint or a logged iteration)."""
        return self.checkpoint.exists() or any(m.get("iteration", 0) > 0 for m in self.metrics())

    @property
    def metrics_path(self) -> Path:
        return self.path / "metrics.jsonl"

    @property
    def checkpoint(self) -> Path:
        return self.path / "checkpoint"

    def metrics(self) -> list[dict]:
        if not self.metrics_path.exists():
            return []
        return read_jsonl(self.metrics_path, "training metrics")

    def keep_metrics(self, upto_iteration: int) -> None:
        """Drop metric lines after `upto_iteration` (those of iterations a resume redoes)."""
        kept = [m for m in self.metrics() if m["iteration"] <= upto_iteration]
        write_text_atomic(self.metrics_path, "".join(json.dumps(m, sort_keys=True) + "\n" for m in kept))

    def log(self, record: dict) -> None:
        with self.metrics_path.open("a") as f:
            f.write(json.dumps(record, sort_keys=True) + "\n")

    def write_summary(self, summary: dict) -> None:
        write_json(self.path / "summary.json", summary)


CONVERGENCE_K = 5  # evaluations in the convergence window
CONVERGENCE_BAND_PCT = 0.2  # their max - min, % of their mean
CONVERGENCE_CRITERION = (
    f"the last {CONVERGENCE_K} evaluations lie within {CONVERGENCE_BAND_PCT}% of their mean (max - min) and "
    "their least-squares slope is not downward by more than a tenth of that band per evaluation"
)


def convergence(evals: list[dict], k: int = CONVERGENCE_K, band_pct: float = CONVERGENCE_BAND_PCT) -> dict:
    """Whether the evaluation costs have converged (`CONVERGENCE_CRITERION`), with the figures it used."""
    costs = np.array([e["total_cost_usd"] for e in evals[-k:]], np.float64)
    if len(costs) < k:
        return {"converged": False, "criterion": CONVERGENCE_CRITERION, "evaluations": len(costs)}
    mean = float(costs.mean())
    spread_pct = 100.0 * float(costs.max() - costs.min()) / mean
    slope_pct = 100.0 * float(np.polyfit(np.arange(k), costs, 1)[0]) / mean
    return {
        "converged": bool(spread_pct <= band_pct and slope_pct >= -band_pct / 10.0),
        "criterion": CONVERGENCE_CRITERION,
        "evaluations": len(costs),
        "spread_pct": spread_pct,
        "slope_pct_per_eval": slope_pct,
    }


def converged(evals: list[dict], k: int) -> dict:
    """Mean of the last `k` evaluations (cost split, CO2, comfort, return, gap, score), with k stated."""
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
    out = {"last_k": len(last)}
    for key in keys:
        values = [e[key] for e in last]
        out[key] = None if any(v is None for v in values) else float(np.mean(values))
    if all("training_days" in e for e in last):  # day sampling: the costs above are the held-out dates'
        out["training_days_total_cost_usd"] = float(np.mean([e["training_days"]["total_cost_usd"] for e in last]))
    return out


def asdict_json(obj) -> dict:
    return json.loads(json.dumps(asdict(obj)))


# trainer settings newer than run directories, at the value that trains as before (all of them flags)
CONFIG_ADDED_LATER = {"bf16": False, "compile": False}


def run_config(cfg) -> dict:
    """A trainer config as its run directory records it (config.json): every field, but one added later
    (`CONFIG_ADDED_LATER`) only where it differs from its old behaviour, so run directories made before it resume."""
    return {k: v for k, v in asdict_json(cfg).items() if not (k in CONFIG_ADDED_LATER and v == CONFIG_ADDED_LATER[k])}


def mean_losses(losses: list[dict]) -> dict:
    """Mean of each loss over the updates that reported it (TD3+BC updates its actor every other step)."""
    keys = sorted({k for loss in losses for k in loss})
    return {k: float(np.mean([loss[k] for loss in losses if k in loss])) for k in keys}
