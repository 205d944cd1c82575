"""Offline training with d3rlpy on a dataset mix (`sbdata train cql|iql|td3bc|bc`).

The dataset is a mix spec over the scenario's datasets, by counts (`schedule:20000,random:20000`) or
by fractions of `total_transitions` (`schedule:0.5,random:0.5`), drawn as in `sbdata.train.buffers`.
Training runs `updates` gradient steps of `batch_size`; every `eval_every` updates the deterministic
policy runs the scenario's evaluation day with the same protocol as online SAC.
"""

from __future__ import annotations

import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

from tqdm import tqdm

from sbdata.d3rlpy_support import import_d3rlpy, replay_buffer
from sbdata.device import autocast, check_bf16, compile_updates, compiled_graph, describe, resolve_device
from sbdata.machine import machine
from sbdata.methods import ALGORITHMS
from sbdata.provenance import environment_digest, eval_config, eval_record
from sbdata.train.batches import ArrayReplay
from sbdata.train.buffers import load_pieces, parse_mix
from sbdata.train.common import (
    RunDir,
    TrainingError,
    TrainingInterrupted,
    check_config,
    converged,
    convergence,
    effective_gamma,
    evaluate_actor,
    mean_losses,
    reference_days,
    run_config,
    set_threads,
)


@dataclass(frozen=True)
class OfflineTrainConfig:
    """Offline training; learning rates and algorithm constants are d3rlpy's documented defaults."""

    algorithm: str = "cql"
    scenario: str = "sb1-summer"
    env: dict = field(default_factory=dict)
    dataset: str = "schedule:0.5,random:0.5"
    total_transitions: int | None = 50_000
    updates: int = 10_000
    batch_size: int = 256
    hidden_units: tuple[int, ...] = (256, 256)
    gamma: float = 0.99
    env_discount: str = "ignore"
    eval_every: int = 1_000
    converged_last_k: int = 3
    stop_when_converged: bool = False  # stop before `updates` once `convergence` holds
    seed: int = 0
    torch_threads: int = 1
    bf16: bool = False  # the updates under bfloat16 autocast (`sbdata.device.autocast`): opt-in, eval/REPORT.md
    compile: bool = False  # torch.compile the updates (`sbdata.device.compile_updates`): opt-in, eval/REPORT.md

    def __post_init__(self) -> None:
        if self.algorithm not in ALGORITHMS:
            raise TrainingError(f"unknown offline algorithm {self.algorithm!r}: choose from {', '.join(ALGORITHMS)}")
        check_config(self, ("updates", "batch_size", "eval_every"))

    @property
    def effective_gamma(self) -> float:
        return effective_gamma(self.gamma, self.env_discount)


def build_algo(cfg: OfflineTrainConfig, device: str = "cpu"):
    """d3rlpy's algorithm for `cfg` on `device` (a resolved one: `sbdata.device.resolve_device`), not built yet."""
    d3rlpy = import_d3rlpy()
    from d3rlpy.models.encoders import VectorEncoderFactory
    from d3rlpy.preprocessing import StandardObservationScaler

    enc = VectorEncoderFactory(hidden_units=list(cfg.hidden_units))
    common = dict(
        batch_size=cfg.batch_size,
        gamma=cfg.effective_gamma,
        actor_encoder_factory=enc,
        critic_encoder_factory=enc,
        observation_scaler=StandardObservationScaler(),
        compile_graph=compiled_graph(device, cfg.compile),
    )
    if cfg.algorithm == "cql":
        return d3rlpy.algos.CQLConfig(**common, tau=0.005).create(device=device)
    if cfg.algorithm == "iql":
        return d3rlpy.algos.IQLConfig(**common, value_encoder_factory=enc).create(device=device)
    if cfg.algorithm == "td3bc":
        return d3rlpy.algos.TD3PlusBCConfig(**common).create(device=device)
    return d3rlpy.algos.BCConfig(
        batch_size=cfg.batch_size,
        encoder_factory=enc,
        observation_scaler=StandardObservationScaler(),
        compile_graph=compiled_graph(device, cfg.compile),
    ).create(device=device)


def dataset_buffer(cfg: OfflineTrainConfig, progress: bool = False):
    """An infinite d3rlpy buffer with exactly the mix's transitions, and the counts per source.

    Datasets of the mix that are not installed are generated from their recipes first.
    """
    sources = parse_mix(cfg.dataset, cfg.scenario, cfg.total_transitions, env=cfg.env)
    if not sources or sum(s.transitions for s in sources) == 0:
        raise TrainingError("offline training needs a non-empty dataset mix")
    pieces = load_pieces(sources, cfg.scenario, cfg.env, cfg.seed, progress)
    buffer = replay_buffer([p.to_d3rlpy() for p in pieces])
    return buffer, {s.dataset_id: s.transitions for s in sources}


def train_offline(cfg: OfflineTrainConfig, run_dir: str | Path, progress: bool = False, device: str = "cpu") -> dict:
    """Train in `run_dir` on torch `device` (`sbdata.device`); returns the summary (also written to summary.json).

    Everything (env keywords, dataset mix, datasets, the device) is checked before the run directory is written;
    missing datasets are generated from their recipes. Offline runs keep no checkpoint: a rerun
    starts again from update 0.
    """
    d3rlpy = import_d3rlpy()
    device = resolve_device(device)
    if cfg.bf16:
        check_bf16(device)
    set_threads(cfg.torch_threads)
    env_cfg = eval_config(cfg.scenario, cfg.env)
    scenario = env_cfg.resolve()
    buffer, counts = dataset_buffer(cfg, progress=progress)
    d3rlpy.seed(cfg.seed)
    algo = build_algo(cfg, device)
    from d3rlpy.algos.utility import build_scalers_with_transition_picker

    build_scalers_with_transition_picker(algo, buffer)  # what d3rlpy's own fit() does first
    algo.build_with_dataset(buffer)
    if cfg.compile:
        compile_updates(algo, device)
    config = {**run_config(cfg), "effective_gamma": cfg.effective_gamma, "environment": environment_digest(env_cfg)}
    run = RunDir(run_dir, config)
    reference = reference_days(run, env_cfg, scenario.evaluation_seed)
    run.keep_metrics(-1)
    run.log({"iteration": 0, "dataset_transitions": buffer.transition_count, "dataset": counts})
    # d3rlpy's own batches, gathered from arrays (CalQL-style returns-to-go need d3rlpy's Transition objects)
    batches = buffer if algo.need_returns_to_go else ArrayReplay(buffer.episodes)
    losses: list[dict] = []
    evals: list[dict] = []
    done = 0
    t0 = time.perf_counter()
    bar = tqdm(
        total=cfg.updates, disable=not progress, file=sys.stderr, unit="upd", desc=f"{cfg.algorithm} {cfg.scenario}"
    )
    try:
        for step in range(1, cfg.updates + 1):
            with autocast(device, cfg.bf16):
                losses.append(algo.update(batches.sample_transition_batch(cfg.batch_size)))
            done = step
            bar.update(1)
            if step % cfg.eval_every == 0 or step == cfg.updates:
                t1 = time.perf_counter()
                day = evaluate_actor(env_cfg, algo.predict, scenario.evaluation_seed)
                record = {
                    "iteration": step,
                    "grad_steps": step,
                    "update_s": t1 - t0,
                    "eval_s": time.perf_counter() - t1,
                    "eval": eval_record(day, reference),
                    **mean_losses(losses),
                }
                run.log(record)
                evals.append(record["eval"])
                bar.set_postfix_str(f"eval ${day['total_cost_usd']:.2f}")
                losses = []
                t0 = time.perf_counter()
                if cfg.stop_when_converged and convergence(evals)["converged"]:
                    break
    except KeyboardInterrupt:
        raise TrainingInterrupted(
            f"stopped after update {done} of {cfg.updates}; offline runs keep no checkpoint, so rerunning the "
            f"command in {run.path} starts again from update 0"
        ) from None
    finally:
        bar.close()
    algo.save(str(run.path / "final.d3"))
    summary = {
        "algorithm": cfg.algorithm,
        "scenario": scenario.name,
        "environment": run.config["environment"],
        "dataset": counts,
        "effective_gamma": cfg.effective_gamma,
        "updates": done,
        "max_updates": cfg.updates,
        "seed": cfg.seed,
        "floor_usd": reference["floor"]["total_cost_usd"],
        "schedule_usd": reference["schedule"]["total_cost_usd"],
        "random_usd": reference["random"]["total_cost_usd"],
        "floor_policy": reference.get("floor_policy", "min-action"),
        "converged": converged(evals, cfg.converged_last_k),
        "convergence": convergence(evals),
        "device": describe(device),
        "bf16": cfg.bf16,
        "compile": cfg.compile,
        "best": min(evals, key=lambda e: e["total_cost_usd"]),
        "last": evals[-1],
        "machine": machine(),
    }
    run.write_summary(summary)
    return summary
