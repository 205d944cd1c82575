"""Online SAC with d3rlpy from a chosen initial-buffer mix (`sbdata train sac`).

An *iteration* collects one episode (288 steps) with the stochastic policy, appends it to a FIFO
replay buffer, then runs `updates_per_iteration` gradient updates of `batch_size`. Before the first
iteration the buffer holds exactly the transitions of the `buffer` mix (`sbdata.train.buffers`).
The discount is explicit: `env_discount="coupled"` trains with gamma x 0.9 (what sbsim's TF-Agents
setup does), `"ignore"` with gamma alone. Every `eval_every` iterations the deterministic policy runs
the scenario's evaluation day. A checkpoint (networks, optimisers, buffer and every random state) is
written every `checkpoint_every` iterations; a rerun in the same directory resumes from it and ends
where an uninterrupted run would.
"""

from __future__ import annotations

import pickle
import random
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from tqdm import tqdm

from sbdata.d3rlpy_support import import_d3rlpy
from sbdata.device import autocast, check_bf16, compile_updates, compiled_graph, describe, resolve_device
from sbdata.env import SB1Env
from sbdata.machine import machine
from sbdata.provenance import environment_digest, eval_config, eval_record
from sbdata.train.batches import ArrayReplay, concat_batches
from sbdata.train.buffers import check_capacity, load_pieces, parse_mix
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
class SACTrainConfig:
    """Online SAC; the defaults are the paper's. Learning rates for actor, critic and temperature."""

    scenario: str = "sb1-summer"
    env: dict = field(default_factory=dict)  # extra env keywords (fidelity, observation, reward_weights, bounds)
    buffer: str = "schedule:1440"  # initial-buffer mix, or "empty"
    iterations: int = 200
    collect_steps: int = 288
    updates_per_iteration: int = 200
    batch_size: int = 256
    buffer_capacity: int = 50_000
    learning_rate: float = 3e-4
    tau: float = 0.005
    hidden_units: tuple[int, ...] = (256, 256)
    gamma: float = 0.99
    env_discount: str = "coupled"  # "coupled": gamma * 0.9 as sbsim + TF-Agents; "ignore": gamma alone
    initial_temperature: float = 1.0
    fixed_temperature: float | None = None  # hold SAC's entropy temperature at this value (no temperature learning)
    keep_demonstrations: bool = False  # the initial buffer is never evicted; batches sample the union uniformly
    stop_when_converged: bool = False  # stop before `iterations` once `convergence` holds
    eval_every: int = 5
    converged_last_k: int = 5
    checkpoint_every: int = 10
    seed: int = 0
    torch_threads: int = 1
    bf16: bool = False  # the updates under bfloat16 autocast (`sbdata.device.autocast`): opt-in, eval/REPORT.md
    compile: bool = False  # torch.compile the updates (`sbdata.device.compile_updates`): opt-in, eval/REPORT.md

    def __post_init__(self) -> None:
        check_config(
            self,
            (
                "iterations",
                "collect_steps",
                "updates_per_iteration",
                "batch_size",
                "buffer_capacity",
                "eval_every",
                "checkpoint_every",
            ),
        )
        if self.learning_rate <= 0 or not 0 < self.tau <= 1:
            raise TrainingError("learning_rate must be > 0 and tau in (0, 1]")
        t = self.fixed_temperature
        if t is not None and (isinstance(t, bool) or not isinstance(t, int | float) or not t > 0):
            raise TrainingError(f"fixed_temperature must be a number > 0 (or None to learn it), got {t!r}")
        if not isinstance(self.keep_demonstrations, bool):
            raise TrainingError(f"keep_demonstrations must be true or false, got {self.keep_demonstrations!r}")

    @property
    def effective_gamma(self) -> float:
        """The discount in the TD target."""
        return effective_gamma(self.gamma, self.env_discount)


def _build_sac(cfg: SACTrainConfig, env, device: str = "cpu", compile_graph: bool = False):
    """d3rlpy's SAC for `cfg`, built for `env`'s spaces on `device` (a resolved one: `sbdata.device.resolve_device`);
    `compile_graph`: d3rlpy's torch.compile + CUDA graphs, which it applies on a GPU only (bench/train_speed.py)."""
    d3rlpy = import_d3rlpy()
    from d3rlpy.models.encoders import VectorEncoderFactory

    enc = VectorEncoderFactory(hidden_units=list(cfg.hidden_units))
    sac = d3rlpy.algos.SACConfig(
        batch_size=cfg.batch_size,
        gamma=cfg.effective_gamma,
        tau=cfg.tau,
        actor_learning_rate=cfg.learning_rate,
        critic_learning_rate=cfg.learning_rate,
        temp_learning_rate=0.0 if cfg.fixed_temperature is not None else cfg.learning_rate,
        initial_temperature=cfg.fixed_temperature if cfg.fixed_temperature is not None else cfg.initial_temperature,
        n_critics=2,
        actor_encoder_factory=enc,
        critic_encoder_factory=enc,
        compile_graph=compile_graph,
    ).create(device=device)
    sac.build_with_env(env)
    return sac


def initial_buffer(cfg: SACTrainConfig, env, progress: bool = False):
    """The FIFO buffer holding exactly the mix's transitions, and the per-source counts.

    Datasets of the mix that are not installed are generated from their recipes first.
    """
    sources = parse_mix(cfg.buffer, cfg.scenario, env=cfg.env)
    check_capacity(sources, cfg.buffer_capacity)
    pieces = load_pieces(sources, cfg.scenario, cfg.env, cfg.seed, progress)
    counts = {s.dataset_id: s.transitions for s in sources}
    if cfg.keep_demonstrations:
        demos = sum(counts.values())
        if demos >= cfg.buffer_capacity:
            raise TrainingError(
                f"keep_demonstrations keeps all {demos:,} initial transitions: the buffer ({cfg.buffer_capacity:,}) "
                "needs room for online ones too"
            )
        buffer = KeptDemonstrations(
            ArrayReplay([p.to_d3rlpy() for p in pieces], env=env),
            ArrayReplay([], cfg.buffer_capacity - demos, env),
        )
        return buffer, counts
    buffer = ArrayReplay([], cfg.buffer_capacity, env)
    for p in pieces:
        buffer.append_episode(p.to_d3rlpy())
    return buffer, counts


class KeptDemonstrations:
    """A replay buffer whose initial demonstrations are never evicted: the demonstrations in one buffer,
    online episodes in a FIFO buffer of the remaining capacity, and batches drawn uniformly over the union
    (the number from the demonstrations is binomial in their share, then the demonstrations' draws, then
    the online ones; from numpy's global RNG, like d3rlpy's own buffers, so a checkpoint's RNG state resumes
    them exactly). Both halves are `ArrayReplay`s."""

    def __init__(self, demonstrations, online) -> None:
        self.demonstrations, self.online = demonstrations, online
        self.demo_episodes = len(demonstrations.episodes)

    @property
    def transition_count(self) -> int:
        return self.demonstrations.transition_count + self.online.transition_count

    @property
    def episodes(self) -> list:
        return list(self.demonstrations.episodes) + list(self.online.episodes)

    def append_episode(self, episode) -> None:
        self.online.append_episode(episode)

    def sample_transition_batch(self, batch_size: int):
        share = self.demonstrations.transition_count / self.transition_count
        k = int(np.random.binomial(batch_size, share))  # noqa: NPY002 - d3rlpy samples from the global RNG too
        demonstrations = self.demonstrations.draw(k)
        online = self.online.draw(batch_size - k)
        return concat_batches([self.demonstrations.gather(demonstrations), self.online.gather(online)])


def collect_episode(env: SB1Env, sac, seed: int, steps: int):
    """One episode with the stochastic policy: a d3rlpy Episode of `steps` transitions and its return."""
    from d3rlpy.dataset import Episode

    obs, _ = env.reset(seed=seed)
    observations, actions, rewards = [obs], [], []
    for _ in range(steps):
        a = np.asarray(sac.sample_action(obs[None]), np.float32)[0]
        obs, r, terminated, truncated, _ = env.step(a)
        observations.append(obs)
        actions.append(a)
        rewards.append(r)
        if terminated or truncated:
            break
    o = np.asarray(observations, np.float32)
    a = np.asarray(actions, np.float32)
    r = np.asarray(rewards, np.float32)[:, None]
    ep = Episode(o, np.vstack([a, np.zeros_like(a[:1])]), np.vstack([r, np.zeros_like(r[:1])]), terminated=False)
    return ep, float(r.sum())


COMPLETE = "complete"  # written last into a checkpoint folder: the folder is whole


def _save_checkpoint(path: Path, iteration: int, sac, buffer, rng: np.random.Generator) -> None:
    """Write the checkpoint into `<path>.tmp`, mark it complete, then swap it in: the old one is moved to
    `<path>.old` first and removed last, so at every moment one whole checkpoint exists (`_recover`)."""
    import shutil

    tmp, old = path.with_name(path.name + ".tmp"), path.with_name(path.name + ".old")
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir(parents=True)
    sac.save_model(str(tmp / "model.pt"))
    episodes = [(e.observations, e.actions, e.rewards, e.terminated) for e in buffer.episodes]
    state = {
        "demo_episodes": getattr(buffer, "demo_episodes", None),
        "iteration": iteration,
        "grad_step": sac.grad_step,
        "episodes": episodes,
        "rng": rng.bit_generator.state,
        "np_random": np.random.get_state(),  # noqa: NPY002 - d3rlpy samples batches from the global RNG
        "random": random.getstate(),
        "torch": __import__("torch").get_rng_state(),
    }
    with (tmp / "state.pkl").open("wb") as f:
        pickle.dump(state, f)
    (tmp / COMPLETE).write_text(f"{iteration}\n")
    if path.exists():
        shutil.rmtree(old, ignore_errors=True)
        path.rename(old)
    tmp.rename(path)
    shutil.rmtree(old, ignore_errors=True)


def _recover(path: Path) -> None:
    """Put back the whole checkpoint a kill mid-swap left as `<path>.tmp` or `<path>.old` (the newest first)."""
    if path.exists():
        return
    for candidate in (path.with_name(path.name + ".tmp"), path.with_name(path.name + ".old")):
        if (candidate / COMPLETE).exists():
            candidate.rename(path)
            return


def _load_checkpoint(path: Path, sac, env, cfg: SACTrainConfig):
    import torch
    from d3rlpy.dataset import Episode

    sac.load_model(str(path / "model.pt"))
    with (path / "state.pkl").open("rb") as f:
        state = pickle.load(f)  # noqa: S301 - written by this trainer in this run directory
    episodes = [Episode(o, a, r, terminated=t) for o, a, r, t in state["episodes"]]
    kept = state.get("demo_episodes")
    if kept is not None:
        demos = ArrayReplay(episodes[:kept], env=env)
        buffer = KeptDemonstrations(demos, ArrayReplay([], cfg.buffer_capacity - demos.transition_count, env))
        for e in episodes[kept:]:
            buffer.append_episode(e)
    else:
        buffer = ArrayReplay([], cfg.buffer_capacity, env)
        for e in episodes:
            buffer.append_episode(e)
    rng = np.random.default_rng()
    rng.bit_generator.state = state["rng"]
    np.random.set_state(state["np_random"])  # noqa: NPY002 - see _save_checkpoint
    random.setstate(state["random"])
    torch.set_rng_state(state["torch"])
    sac._grad_step = state["grad_step"]
    return state["iteration"], buffer, rng


def train_sac(
    cfg: SACTrainConfig,
    run_dir: str | Path,
    progress: bool = False,
    on_checkpoint: Callable[[int], None] | None = None,
    device: str = "cpu",
) -> dict:
    """Train (or resume) SAC in `run_dir` on torch `device` (`sbdata.device`); returns the summary (also written
    to summary.json).

    Everything (env keywords, buffer mix, datasets, the device) is checked before the run directory is written.
    Ctrl-C stops at once; the run resumes from its last checkpoint when the command is rerun.
    `on_checkpoint(iteration)` is called after each checkpoint written during the iterations, with the
    run directory whole (a study's Ray task copies it to the driver from there).
    """
    d3rlpy = import_d3rlpy()
    device = resolve_device(device)
    if cfg.bf16:
        check_bf16(device)
    set_threads(cfg.torch_threads)
    env_cfg = eval_config(cfg.scenario, cfg.env)
    config = {
        "algorithm": "sac",
        **run_config(cfg),
        "effective_gamma": cfg.effective_gamma,
        "environment": environment_digest(env_cfg),
    }
    scenario = env_cfg.resolve()
    env = SB1Env(scenario=cfg.scenario, **cfg.env)
    d3rlpy.seed(cfg.seed)
    sac = _build_sac(cfg, env, device, compile_graph=compiled_graph(device, cfg.compile))
    if cfg.compile:
        compile_updates(sac, device)
    buffer, counts = initial_buffer(cfg, env, progress=progress)
    run = RunDir(run_dir, config)
    reference = reference_days(run, env_cfg, scenario.evaluation_seed)
    rng = np.random.default_rng(cfg.seed)
    start = 0
    _recover(run.checkpoint)
    if run.checkpoint.exists():
        try:
            start, buffer, rng = _load_checkpoint(run.checkpoint, sac, env, cfg)
        except Exception as exc:  # a torn or foreign checkpoint can fail in torch, pickle or numpy
            raise TrainingError(
                f"checkpoint {run.checkpoint} cannot be resumed ({type(exc).__name__}: {exc}); "
                "delete it to start the run again"
            ) from exc
        run.keep_metrics(start)
    else:
        run.keep_metrics(0)
        run.log({"iteration": 0, "buffer_transitions": buffer.transition_count, "initial_buffer": counts})
    evals = [m["eval"] for m in run.metrics() if "eval" in m]
    done = start
    bar = tqdm(
        total=cfg.iterations,
        initial=start,
        disable=not progress,
        file=sys.stderr,
        unit="it",
        desc=f"sac {cfg.scenario}",
    )
    try:
        for it in range(start + 1, cfg.iterations + 1):
            if cfg.stop_when_converged and convergence(evals)["converged"]:
                break
            t0 = time.perf_counter()
            episode, ret = collect_episode(env, sac, int(rng.integers(2**31 - 1)), cfg.collect_steps)
            buffer.append_episode(episode)
            t1 = time.perf_counter()
            with autocast(device, cfg.bf16):
                losses = [
                    sac.update(buffer.sample_transition_batch(cfg.batch_size)) for _ in range(cfg.updates_per_iteration)
                ]
            t2 = time.perf_counter()
            record = {
                "iteration": it,
                "env_steps": it * cfg.collect_steps,
                "grad_steps": sac.grad_step,
                "buffer_transitions": buffer.transition_count,
                "collect_return": ret,
                "collect_s": t1 - t0,
                "update_s": t2 - t1,
                **mean_losses(losses),
            }
            if it % cfg.eval_every == 0 or it == cfg.iterations:
                day = evaluate_actor(env_cfg, sac.predict, scenario.evaluation_seed)
                record["eval"] = eval_record(day, reference)
                evals.append(record["eval"])
                bar.set_postfix_str(f"eval ${day['total_cost_usd']:.2f}")
            record["eval_s"] = time.perf_counter() - t2
            run.log(record)
            done = it
            if it % cfg.checkpoint_every == 0 or it == cfg.iterations:
                _save_checkpoint(run.checkpoint, it, sac, buffer, rng)
                if on_checkpoint is not None:
                    on_checkpoint(it)
            bar.update(1)
    except KeyboardInterrupt:
        saved = _checkpoint_iteration(run.checkpoint)
        raise TrainingInterrupted(
            f"stopped after iteration {done} of {cfg.iterations}; the checkpoint in {run.checkpoint} is at iteration "
            f"{saved}: rerun the same command to resume from it"
        ) from None
    finally:
        bar.close()
    if done != cfg.iterations or not run.checkpoint.exists() or _checkpoint_iteration(run.checkpoint) != done:
        _save_checkpoint(run.checkpoint, done, sac, buffer, rng)  # stopped early at convergence
    sac.save(str(run.path / "final.d3"))
    evals = [m["eval"] for m in run.metrics() if "eval" in m]
    summary = {
        "algorithm": "sac",
        "scenario": scenario.name,
        "environment": run.config["environment"],
        "buffer": cfg.buffer,
        "initial_buffer": counts,
        "effective_gamma": cfg.effective_gamma,
        "iterations": done,
        "max_iterations": cfg.iterations,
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
        "best": min(evals, key=lambda e: e["total_cost_usd"]) if evals else None,
        "last": evals[-1] if evals else None,
        "machine": machine(),
    }
    run.write_summary(summary)
    return summary


def _checkpoint_iteration(path: Path) -> int:
    """The iteration a checkpoint was saved at (0 when there is none)."""
    if not (path / "state.pkl").exists():
        return 0
    with (path / "state.pkl").open("rb") as f:
        return int(pickle.load(f)["iteration"])  # noqa: S301 - written by this trainer
