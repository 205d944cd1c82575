"""Trainer speed: the trainers' SAC updates per second beside a plain eager-torch update of the same networks
(the bound d3rlpy's bookkeeping is measured against), with torch.compile and thread variants; then the offline
algorithms and the share of an online SAC iteration spent outside updates (collection, evaluation, logging).

    python bench/train_speed.py                  # generates sbdata/sb1-summer's schedule and random datasets if missing
    python bench/train_speed.py --only-sac --rounds 5
    python bench/train_speed.py --compile        # also torch.compile (about 17 s of compilation a variant here)
    python bench/train_speed.py --device cuda    # on a GPU (d3rlpy's own compiled mode there: compile_graph)

The eager-torch update is SAC written out in torch alone: the trainers' three 256x256 networks (the squashed
Gaussian actor, two critics, their targets) and the learned temperature, at batch 256 with the trainers'
constants, fed the same array batches (`sbdata.train.batches.ArrayReplay`) moved to the device the same way.
It is a bound: the same arithmetic without d3rlpy's dataclasses, metric dicts and per-update checks.

Every variant is timed in each of `--rounds` rounds, interleaved, and the table gives the median round, so a
load that comes and goes on a shared machine falls on all of them alike. The ratio column divides by the
eager-torch update at the same thread count, measured in the same rounds.

torch.compile (`--compile`): on the CPU, d3rlpy's `compile_graph` does nothing (it applies only when the device
name contains "cuda"), so the bench compiles d3rlpy's critic and actor gradient functions as `sbdata train
--compile` does there (`sbdata.device.compile_updates`: what d3rlpy's `CudaGraphWrapper` compiles on a GPU,
without the CUDA graph), and compiles the eager update's two loss functions; on a GPU it times d3rlpy's own
`compile_graph` (torch.compile and CUDA graphs). The trainers compile only when asked (off by default): a
faster path counts only once converged costs are shown not to move (issue 36; figures in eval/REPORT.md).

bf16 (`--bf16`): every update under `torch.autocast(..., torch.bfloat16)`, as `sbdata train --bf16` runs them.
On a CPU without bfloat16 units (AVX-512 BF16 or AMX) it is an order of magnitude slower, so it is timed only
when asked for.

Batches of 256 from a 50,000-transition buffer (schedule + random), 256x256 networks, as the trainers use.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import statistics
import tempfile
import time
from pathlib import Path

from sbdata.d3rlpy_support import import_d3rlpy
from sbdata.device import autocast, bf16_units, compile_updates, describe, resolve_device
from sbdata.machine import cpu_model
from sbdata.train.batches import ArrayReplay
from sbdata.train.common import set_threads
from sbdata.train.offline import OfflineTrainConfig, build_algo, dataset_buffer
from sbdata.train.online import SACTrainConfig, _build_sac, train_sac


class EagerSAC:
    """SAC's update in plain torch, with the trainers' networks and constants (`SACTrainConfig`'s defaults)."""

    def __init__(self, obs_size: int, action_size: int, device: str, compiled: bool = False) -> None:
        import torch
        from torch import nn

        cfg = SACTrainConfig()
        h1, h2 = cfg.hidden_units

        def mlp(n_in: int) -> nn.Sequential:
            return nn.Sequential(nn.Linear(n_in, h1), nn.ReLU(), nn.Linear(h1, h2), nn.ReLU())

        self.torch, self.device, self.action_size = torch, device, action_size
        self.gamma, self.tau = cfg.effective_gamma, cfg.tau
        self.actor = nn.ModuleDict(
            {"enc": mlp(obs_size), "mu": nn.Linear(h2, action_size), "logstd": nn.Linear(h2, action_size)}
        )
        self.critics = nn.ModuleList([nn.Sequential(mlp(obs_size + action_size), nn.Linear(h2, 1)) for _ in range(2)])
        self.targets = nn.ModuleList([nn.Sequential(mlp(obs_size + action_size), nn.Linear(h2, 1)) for _ in range(2)])
        self.targets.load_state_dict(self.critics.state_dict())
        self.log_temp = nn.Parameter(torch.zeros(1, 1, device=device))  # log(1.0), the initial temperature
        for m in (self.actor, self.critics, self.targets):
            m.to(device)
        lr = cfg.learning_rate
        self.actor_optim = torch.optim.Adam(self.actor.parameters(), lr)
        self.critic_optim = torch.optim.Adam(self.critics.parameters(), lr)
        self.temp_optim = torch.optim.Adam([self.log_temp], lr)
        self.critic_loss, self.actor_loss = self._critic_loss, self._actor_loss
        if compiled:
            self.critic_loss, self.actor_loss = torch.compile(self._critic_loss), torch.compile(self._actor_loss)

    def _sample(self, obs):
        h = self.actor["enc"](obs)
        mu, std = self.actor["mu"](h), self.actor["logstd"](h).clamp(-20.0, 2.0).exp()
        u = mu + std * self.torch.randn_like(mu)
        action = self.torch.tanh(u)
        log_prob = (-((u - mu) ** 2) / (2 * std**2) - std.log() - 0.9189385332046727).sum(1, keepdim=True)
        return action, log_prob - self.torch.log(1.0 - action**2 + 1e-6).sum(1, keepdim=True)

    def _q(self, nets, obs, action):
        x = self.torch.cat([obs, action], 1)
        return [net(x) for net in nets]

    def _critic_loss(self, obs, act, rew, next_obs, terminal):
        with self.torch.no_grad():
            next_action, log_prob = self._sample(next_obs)
            target = self.torch.min(*self._q(self.targets, next_obs, next_action)) - self.log_temp.exp() * log_prob
            y = rew + self.gamma * target * (1.0 - terminal)
        return sum(((q - y) ** 2).mean() for q in self._q(self.critics, obs, act))

    def _actor_loss(self, obs):
        action, log_prob = self._sample(obs)
        return log_prob, self.torch.min(*self._q(self.critics, obs, action))

    def update(self, batch) -> None:
        """One update in d3rlpy's order: the critics, the temperature, the actor (with the new temperature), the
        targets' soft update."""
        torch = self.torch

        def tensor(a):
            return torch.from_numpy(a).to(self.device)

        obs, act, rew = tensor(batch.observations), tensor(batch.actions), tensor(batch.rewards)
        next_obs, terminal = tensor(batch.next_observations), tensor(batch.terminals)
        self.critic_optim.zero_grad()
        self.critic_loss(obs, act, rew, next_obs, terminal).backward()
        self.critic_optim.step()
        self.critics.eval()  # as d3rlpy's actor update (no layer here depends on it)
        log_prob, q = self.actor_loss(obs)
        self.temp_optim.zero_grad()
        (-(self.log_temp.exp() * (log_prob.detach() - self.action_size)).mean()).backward()
        self.temp_optim.step()
        self.actor_optim.zero_grad()  # the critics' share of this loss's gradient is cleared by their next update
        (self.log_temp.exp().detach() * log_prob - q).mean().backward()
        self.actor_optim.step()
        self.critics.train()
        with torch.no_grad():
            for t, c in zip(self.targets.parameters(), self.critics.parameters(), strict=True):
                t.mul_(1.0 - self.tau).add_(c, alpha=self.tau)


def sac_variants(env, buffer, device: str, with_compile: bool, with_bf16: bool) -> dict:
    """name -> (torch threads, one update with its batch). The trainers' SAC is theirs (`_build_sac`)."""

    arrays = ArrayReplay(buffer.episodes)
    obs_size, action_size = env.observation_space.shape[0], env.action_space.shape[0]
    eager, sac = EagerSAC(obs_size, action_size, device), _build_sac(SACTrainConfig(), env, device)
    out = {
        "eager torch (the bound)": (1, lambda: eager.update(arrays.sample_transition_batch(256))),
        "d3rlpy's batches": (1, lambda: sac.update(buffer.sample_transition_batch(256))),
        "array batches (the trainers)": (1, lambda: sac.update(arrays.sample_transition_batch(256))),
        "eager torch, 2 threads": (2, lambda: eager.update(arrays.sample_transition_batch(256))),
        "array batches, 2 threads": (2, lambda: sac.update(arrays.sample_transition_batch(256))),
    }
    if with_bf16:

        def bf16():
            with autocast(device, True):
                sac.update(arrays.sample_transition_batch(256))

        out["array batches, bf16 autocast"] = (1, bf16)
    if with_compile:
        compiled_eager = EagerSAC(obs_size, action_size, device, compiled=True)
        if device.startswith("cuda"):  # d3rlpy's own compiled mode: torch.compile and CUDA graphs
            compiled, label = _build_sac(SACTrainConfig(), env, device, compile_graph=True), "compile_graph (d3rlpy's)"
        else:
            compiled, label = _build_sac(SACTrainConfig(), env, device), "torch.compile of d3rlpy's grad functions"
            compile_updates(compiled, device)  # what sbdata train --compile does on the CPU
        out["eager torch, torch.compile"] = (1, lambda: compiled_eager.update(arrays.sample_transition_batch(256)))
        out[f"array batches, {label}"] = (1, lambda: compiled.update(arrays.sample_transition_batch(256)))
    return out


def time_variants(variants: dict, n: int, rounds: int, device: str) -> dict:
    """Median updates/s of each variant over `rounds` interleaved rounds of `n` updates (after 10 warm-ups; a
    compiled variant compiles in its warm-up, timed separately)."""
    import torch

    sync = torch.cuda.synchronize if device.startswith("cuda") else (lambda: None)
    rates: dict[str, list[float]] = {k: [] for k in variants}
    warm: dict[str, float] = {}
    for name, (threads, run) in variants.items():
        set_threads(threads)
        t = time.perf_counter()
        for _ in range(10):
            run()
        sync()
        warm[name] = time.perf_counter() - t
    for _ in range(rounds):
        for name, (threads, run) in variants.items():
            set_threads(threads)
            sync()
            t = time.perf_counter()
            for _ in range(n):
                run()
            sync()
            rates[name].append(n / (time.perf_counter() - t))
    set_threads(1)
    return {k: (statistics.median(v), warm[k], min(v), max(v)) for k, v in rates.items()}


def sampling_ms(batches, n: int = 200) -> float:
    """Milliseconds per batch of 256."""
    t = time.perf_counter()
    for _ in range(n):
        batches.sample_transition_batch(256)
    return 1e3 * (time.perf_counter() - t) / n


def offline_updates_per_second(algorithm: str, buffer, n: int, device: str) -> float:
    from d3rlpy.algos.utility import build_scalers_with_transition_picker

    algo = build_algo(OfflineTrainConfig(algorithm=algorithm), device)
    build_scalers_with_transition_picker(algo, buffer)
    algo.build_with_dataset(buffer)
    batches = ArrayReplay(buffer.episodes)
    for _ in range(10):
        algo.update(batches.sample_transition_batch(256))
    t = time.perf_counter()
    for _ in range(n):
        algo.update(batches.sample_transition_batch(256))
    return n / (time.perf_counter() - t)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--updates", type=int, default=300, help="updates per variant and round")
    parser.add_argument("--rounds", type=int, default=3, help="interleaved rounds; the table gives the median")
    parser.add_argument("--iterations", type=int, default=5, help="SAC iterations for the time split")
    parser.add_argument("--only-sac", action="store_true", help="only the SAC table")
    parser.add_argument("--compile", action="store_true", help="also time torch.compile (or compile_graph on a GPU)")
    parser.add_argument("--bf16", action="store_true", help="also time bf16 autocast (slow without BF16 units)")
    parser.add_argument("--device", default="cpu", help="cpu, cuda, cuda:N or auto")
    args = parser.parse_args()
    import torch

    import_d3rlpy()
    from sbdata.env import SB1Env

    device = resolve_device(args.device)
    set_threads(1)
    buffer, _ = dataset_buffer(OfflineTrainConfig(dataset="schedule:0.5,random:0.5", total_transitions=50_000))
    env = SB1Env()
    print(
        f"machine: {cpu_model()} ({torch.backends.cpu.get_cpu_capability()}); device {describe(device)}; "
        f"torch {torch.__version__}; batch 256; 256x256 networks; "
        f"bfloat16 units: {'yes' if bf16_units(device) else 'no'}"
    )
    d3rlpy_ms, arrays_ms = sampling_ms(buffer), sampling_ms(ArrayReplay(buffer.episodes))
    print(f"a batch of 256: d3rlpy {d3rlpy_ms:.2f} ms, arrays {arrays_ms:.3f} ms ({d3rlpy_ms / arrays_ms:.0f}x)")
    variants = sac_variants(env, buffer, device, args.compile, args.bf16)
    rates = time_variants(variants, args.updates, args.rounds, device)
    print(f"\nSAC updates/s (sampling included; median of {args.rounds} interleaved rounds of {args.updates}):\n")
    print("| SAC update | torch threads | updates/s | range over rounds | ratio to eager torch | warm-up s (10) |")
    print("|---|---|---|---|---|---|")
    for name, (rate, warm, low, high) in rates.items():
        threads = variants[name][0]
        bound = rates["eager torch, 2 threads" if threads == 2 else "eager torch (the bound)"][0]
        print(f"| {name} | {threads} | {rate:.1f} | {low:.1f}-{high:.1f} | {rate / bound:.2f} | {warm:.1f} |")
    if not args.bf16:
        print(f"\nbf16 autocast not timed (--bf16 times it; bfloat16 units here: {bf16_units(device)})")
    if args.only_sac:
        return
    print("\n| offline algorithm | updates/s (array batches, 1 thread) |\n|---|---|")
    for algorithm in ("cql", "iql", "td3bc", "bc"):
        n = args.updates if algorithm != "cql" else max(args.updates // 5, 20)
        print(f"| {algorithm} | {offline_updates_per_second(algorithm, buffer, n, device):.1f} |")
    with tempfile.TemporaryDirectory() as run:
        cfg = SACTrainConfig(iterations=args.iterations, eval_every=1, checkpoint_every=args.iterations)
        t = time.perf_counter()
        train_sac(cfg, Path(run) / "sac", device=device)
        total = time.perf_counter() - t
        metrics = [json.loads(x) for x in (Path(run) / "sac" / "metrics.jsonl").read_text().splitlines()][1:]
    update = sum(m["update_s"] for m in metrics)
    collect = sum(m["collect_s"] for m in metrics)
    evaluate = sum(m["eval_s"] for m in metrics)
    per_it = (collect + update + evaluate) / len(metrics)
    print(
        f"\nSAC iteration (collect 288 + 200 updates, evaluation every iteration): {per_it:.2f} s; "
        f"outside updates {100 * (collect + evaluate) / (collect + update + evaluate):.1f}% "
        f"(collect {collect / len(metrics):.2f} s, eval {evaluate / len(metrics):.2f} s); "
        f"run with setup and floor measurement {total:.1f} s"
    )
    default = (collect + evaluate / 5) / (collect + update + evaluate / 5)
    print(f"with the default evaluation every 5 iterations: outside updates {100 * default:.1f}%")


if __name__ == "__main__":
    with contextlib.suppress(KeyboardInterrupt):
        main()
