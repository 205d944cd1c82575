"""Environment speed: single-env steps/s and vector-env env-steps/s at B = 1, 64, 1024 (zone fidelity),
against the grid fidelity and sbsim's 4.75 s per step (its full-size RL path on this machine type).

    python bench/env_speed.py                # the full-size sb1-summer scenario
    python bench/env_speed.py --episodes 2   # more episodes per measurement
    python bench/env_speed.py --scenario sb1-realistic-winter-days --zone-models network projected

Figures are whole episodes (288 steps) with random actions, reset included; the reset share is printed.
Batches of `PARALLEL_MIN_BATCH` buildings or more run their kernels on numba's threads; the vector rows
are measured with every core's thread (NUMBA_NUM_THREADS) and with one, in the same run.
`bench/threads_under_load.py` measures the same next to busy processes.
The best of `--repeats` measurements is printed: on a shared VM the others mostly measure the neighbours.
"""

from __future__ import annotations

import argparse
import os
import platform
import time

import numba
import numpy as np

import sbdata  # noqa: F401
from sbdata.env import SB1Env, SB1VectorEnv
from sbdata.machine import cpu_model
from sbdata.sim.jit import PARALLEL_MIN_BATCH, kernel_threads, set_kernel_threads

SBSIM_S_PER_STEP = 4.75


def best(measure, repeats: int) -> dict:
    """The fastest of `repeats` runs of `measure()` (by its first figure)."""
    return max((measure() for _ in range(repeats)), key=lambda r: next(iter(r.values())))


def single(kwargs: dict, episodes: int) -> dict:
    env = SB1Env(**kwargs)
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1, 1, (288, 2)).astype(np.float32)
    env.reset(seed=0)
    for a in actions[:10]:
        env.step(a)  # warm-up
    reset_s = step_s = 0.0
    steps = 0
    for e in range(episodes):
        t = time.perf_counter()
        env.reset(seed=e)
        reset_s += time.perf_counter() - t
        t = time.perf_counter()
        for a in actions:
            env.step(a)
        step_s += time.perf_counter() - t
        steps += len(actions)
    return {
        "steps_per_s": steps / (reset_s + step_s),
        "step_only_per_s": steps / step_s,
        "day_s": (reset_s + step_s) / episodes,
        "reset_share": reset_s / (reset_s + step_s),
    }


def vector(kwargs: dict, batch: int, episodes: int) -> dict:
    env = SB1VectorEnv(num_envs=batch, **kwargs)
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1, 1, (288, batch, 2)).astype(np.float32)
    env.reset(seed=0)
    env.step(actions[0])
    reset_s = step_s = 0.0
    for e in range(episodes):
        t = time.perf_counter()
        env.reset(seed=1000 * e)
        reset_s += time.perf_counter() - t
        t = time.perf_counter()
        for a in actions:
            env.step(a)
        step_s += time.perf_counter() - t
    steps = episodes * 288 * batch
    return {
        "env_steps_per_s": steps / (reset_s + step_s),
        "step_only_per_s": steps / step_s,
        "reset_share": reset_s / (reset_s + step_s),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--scenario", default="sb1-summer")
    parser.add_argument("--episodes", type=int, default=1)
    parser.add_argument("--plan-scale", type=float, default=None, help="a smaller plan (needs its zone fit)")
    parser.add_argument("--grid-steps", type=int, default=12, help="grid-fidelity steps to time (0 to skip)")
    parser.add_argument("--repeats", type=int, default=3, help="measurements per figure; the best is printed")
    parser.add_argument("--batches", type=int, nargs="+", default=[1, 64, 1024], help="vector-env sizes B")
    parser.add_argument(
        "--zone-models",
        nargs="+",
        default=["network"],
        choices=("network", "projected"),
        help="zone models to time, each in the same run (projected: realistic -days/-week)",
    )
    args = parser.parse_args()
    kwargs = {"scenario": args.scenario}
    if args.plan_scale is not None:
        kwargs.update(plan_scale=args.plan_scale, calibrated=False)
    machine = cpu_model()
    threads = max(kernel_threads(), numba.config.NUMBA_NUM_THREADS)
    print(
        f"machine: {machine}, {os.cpu_count()} CPUs, {platform.python_implementation()} {platform.python_version()}, "
        f"numba {numba.__version__} with {threads} threads"
    )
    rates = {}
    for model in args.zone_models:
        s = best(lambda model=model: single({**kwargs, "zone_model": model}, args.episodes), args.repeats)
        rates[model] = s["steps_per_s"]
        print(
            f"single env, zone fidelity, {model}: {s['steps_per_s']:,.0f} steps/s (steps only "
            f"{s['step_only_per_s']:,.0f}); one day {1000 * s['day_s']:.1f} ms; reset {100 * s['reset_share']:.1f}% "
            f"of it; {SBSIM_S_PER_STEP * s['steps_per_s']:,.0f}x sbsim"
        )
    print("| zone model | B | threads | env-steps/s | steps only | reset share | x sbsim |")
    print("|---|---|---|---|---|---|---|")
    for model in args.zone_models:
        for b in args.batches:
            for n in [threads, 1] if b >= PARALLEL_MIN_BATCH and threads > 1 else [1]:
                set_kernel_threads(n)
                v = best(lambda b=b, m=model: vector({**kwargs, "zone_model": m}, b, args.episodes), args.repeats)
                print(
                    f"| {model} | {b} | {n} | {v['env_steps_per_s']:,.0f} | {v['step_only_per_s']:,.0f} | "
                    f"{100 * v['reset_share']:.1f}% | {SBSIM_S_PER_STEP * v['env_steps_per_s']:,.0f} |"
                )
    set_kernel_threads(kernel_threads())
    if args.grid_steps:
        env = SB1Env(fidelity="grid", **kwargs)
        env.reset(seed=0)
        env.step(np.zeros(2, np.float32))
        t = time.perf_counter()
        for _ in range(args.grid_steps):
            env.step(np.zeros(2, np.float32))
        g = (time.perf_counter() - t) / args.grid_steps
        print(
            f"grid fidelity: {g:.3f} s/step ({1 / g:.1f} steps/s), {SBSIM_S_PER_STEP / g:.1f}x sbsim; "
            + ", ".join(f"zone ({m}) is {g * r:,.0f}x the grid" for m, r in rates.items())
        )


if __name__ == "__main__":
    main()
