"""Seconds per step and peak memory of the grid simulator on the three sbsim reference plan sizes, and of the
realistic profile's full-size grid beside the sbsim profile's.

    python bench/sim_speed.py [--steps 21] [--repeats 3] [--plans 0.25 0.5 1.0] [--no-numpy] [--profiles-only]

Each plan runs in its own process per code path (so its peak RSS is its own): the compiled grid
step, then the same model on the numpy reference code (`GridModel.reference()`: the numpy solve,
shuffle and means the compiled kernels reproduce bit for bit, i.e. the grid step before it was
compiled), back to back. sbsim's speed-measurement setup: fixed action 310 K / 285 K, replay
weather from 2023-07-06 07:00 UTC (00:00 PDT), one untimed warm-up step, then `--steps` timed
steps; the window runs `--repeats` times from the same reset and the best mean is kept (the steps
are the same work each time, so the best is the least disturbed by other load). The baseline is
sbsim on this machine type (`shared/reference/sbsim/README.md`, "Speed of sbsim"): simulator-only
seconds per step, peak RSS and mean Jacobi iterations per step over its window; the ratios printed
are sbsim / sbdata, and numpy / compiled.

The profiles table runs the generated full-size SB1 plan (126 zones) on each physics profile at its own cell
size (sbsim 0.1 m; realistic 0.2 m, the exact implicit step with interior mass, internal gains and the sized
plant) at grid fidelity, with the same weather, action and window: a step's seconds, the build (the realistic
profile factors its matrix and sizes its plant then) and the peak RSS, each in its own process.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import resource
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
SHARED = ROOT.parent / "shared"
SBSIM = {  # plan: (s/step simulator only, s/step RL path, peak RSS GB, mean iterations/step)
    "0.25": (0.30, 0.39, 0.93, 15.5),
    "0.5": (1.01, 1.11, 1.40, 17.7),
    "1.0": (4.08, 4.75, 3.49, 18.3),
}


def measure(plan_name: str, steps: int, repeats: int, numpy_code: bool) -> dict:
    from sbdata.sim.inputs.weather import ReplayWeather
    from sbdata.sim.simulator import make_building, reset, step

    plan = np.load(SHARED / "reference/sbsim" / f"plan_{plan_name}.npy")
    weather = ReplayWeather.from_csv(SHARED / "data/local_weather_moffett_field_20230701_20231122.csv")
    t = time.perf_counter()
    building = make_building(plan, weather)
    build_s = time.perf_counter() - t
    if numpy_code:
        building = dataclasses.replace(building, thermal=building.thermal.reference())
    best = np.inf
    for _ in range(repeats):
        state = reset(building, 1688626800.0, 1, 294.0, seeds=[0], n_steps=steps + 1)
        step(building, state, 310.0, 285.0)  # warm-up, untimed (the first one also loads the kernels)
        iterations = []
        t = time.perf_counter()
        for _ in range(steps):
            iterations.append(int(step(building, state, 310.0, 285.0)["iterations"][0]))
        best = min(best, (time.perf_counter() - t) / steps)
    peak_gb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024 / 1e9
    return {
        "plan": plan_name,
        "cells": int(plan.size),
        "build_s": build_s,
        "s_per_step": best,
        "peak_rss_gb": peak_gb,
        "mean_iterations": float(np.mean(iterations)),
    }


def measure_profile(profile: str, steps: int, repeats: int) -> dict:
    """The generated full-size plan on `profile` at its own cell size, timed like `measure`."""
    from sbdata.sim.inputs.weather import ReplayWeather
    from sbdata.sim.plan.plan_generator import generate_sb1_plan
    from sbdata.sim.profiles import get_profile
    from sbdata.sim.simulator import make_building, reset, step

    name, _, option = profile.partition("+")  # "realistic+radiation": with Physics.interior_radiation
    base = get_profile(name)
    cell = base.building.cell_size_m
    plan = generate_sb1_plan(scale=1.0, cell_size_m=cell)
    weather = ReplayWeather.from_csv(SHARED / "data/local_weather_moffett_field_20230701_20231122.csv")
    t = time.perf_counter()
    if option == "radiation":
        physics = base.physics.replace(interior_radiation=True)
        building = make_building(
            plan, weather, physics=physics, config=base.building, plant=base.plant, gains=base.gains
        )
    else:
        building = make_building(plan, weather, physics=profile)
    build_s = time.perf_counter() - t
    best = np.inf
    for _ in range(repeats):
        state = reset(building, 1688626800.0, 1, 294.0, seeds=[0], n_steps=steps + 1)
        step(building, state, 310.0, 285.0)
        t = time.perf_counter()
        for _ in range(steps):
            step(building, state, 310.0, 285.0)
        best = min(best, (time.perf_counter() - t) / steps)
    return {
        "profile": profile,
        "cell_m": cell,
        "cells": int(plan.size),
        "build_s": build_s,
        "s_per_step": best,
        "peak_rss_gb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024 / 1e9,
    }


def child(name: str, args: argparse.Namespace, numpy_code: bool = False, profile: bool = False) -> dict:
    command = [sys.executable, __file__, "--child", name, "--steps", str(args.steps), "--repeats", str(args.repeats)]
    flags = (["--numpy-child"] if numpy_code else []) + (["--profile-child"] if profile else [])
    out = subprocess.run(command + flags, capture_output=True, text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def profiles_table(args: argparse.Namespace) -> None:
    print(f"{'profile':>19} {'cell m':>6} {'cells':>8} {'build s':>8} {'s/step':>8} {'peak GB':>8}")
    for name in ("sbsim", "realistic", "realistic+radiation"):
        r = child(name, args, profile=True)
        print(
            f"{name:>19} {r['cell_m']:>6.1f} {r['cells']:>8} {r['build_s']:>8.2f} {r['s_per_step']:>8.4f} "
            f"{r['peak_rss_gb']:>8.2f}",
            flush=True,
        )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--steps", type=int, default=21, help="timed steps after the warm-up (default 21)")
    parser.add_argument("--repeats", type=int, default=3, help="timed windows per run, best kept (default 3)")
    parser.add_argument("--plans", nargs="*", default=list(SBSIM), help="plan sizes (default 0.25 0.5 1.0)")
    parser.add_argument("--no-numpy", action="store_true", help="skip the numpy reference runs")
    parser.add_argument("--child", help=argparse.SUPPRESS)
    parser.add_argument("--numpy-child", action="store_true", help=argparse.SUPPRESS)
    parser.add_argument("--profile-child", action="store_true", help=argparse.SUPPRESS)
    parser.add_argument("--profiles-only", action="store_true", help="only the physics profiles' full-size table")
    args = parser.parse_args()
    if args.child:
        run = measure_profile(args.child, args.steps, args.repeats) if args.profile_child else None
        print(json.dumps(run or measure(args.child, args.steps, args.repeats, args.numpy_child)))
        return
    if args.profiles_only:
        profiles_table(args)
        return
    header = f"{'plan':>5} {'cells':>8} {'s/step':>8} {'numpy s/step':>12} {'x numpy':>8} {'sbsim s/step':>12} "
    header += f"{'speed-up':>9} {'RL-path x':>9} {'peak GB':>8} {'numpy GB':>8} {'sbsim GB':>8} {'iters':>6} "
    header += f"{'sbsim iters':>11}"
    print(header)
    for name in args.plans:
        r = child(name, args, numpy_code=False)
        ref = None if args.no_numpy else child(name, args, numpy_code=True)
        if ref is not None and ref["mean_iterations"] != r["mean_iterations"]:
            raise AssertionError(f"plan {name}: the numpy reference iterated differently ({ref} vs {r})")
        sim, rl, gb, iters = SBSIM[name]
        old_s = (
            f"{ref['s_per_step']:>12.4f} {ref['s_per_step'] / r['s_per_step']:>7.1f}x" if ref else f"{'-':>12} {'-':>8}"
        )
        old_gb = f"{ref['peak_rss_gb']:>8.2f}" if ref else f"{'-':>8}"
        print(
            f"{name:>5} {r['cells']:>8} {r['s_per_step']:>8.4f} {old_s} {sim:>12.2f} {sim / r['s_per_step']:>8.1f}x "
            f"{rl / r['s_per_step']:>8.1f}x {r['peak_rss_gb']:>8.2f} {old_gb} {gb:>8.2f} {r['mean_iterations']:>6.1f} "
            f"{iters:>11.1f}",
            flush=True,
        )
    print()
    profiles_table(args)


if __name__ == "__main__":
    main()
