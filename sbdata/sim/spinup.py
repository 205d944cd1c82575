"""Reset temperature fields, standing in for sbsim's `reset_temps.npy` (spec §1.4, §2.7), which is not public.

A uniform field is not what a building in service looks like: its envelope and the air near it carry
the gradient of days of operation. Two ways to build one:

- `operational_spinup` (the scenarios' default): the grid runs for `days` days before the scenario
  start, in the scenario's weather, under a named rule policy with sbsim's own thermostats, VAVs, air
  handler and boiler: nothing but the building's devices put heat in or take it out. The field at the
  scenario start is the reset field: a state the building in service reaches by itself (after a week
  its weekly cost repeats within about 2%; docs/calibration.md).
- `conditioned_spinup` (`reset="conditioned"`, sbdata 0.1's calibration): minimum action plus an ideal
  controller that, after every step, shifts each zone's air cells so the zone mean is back at `hold_k`.
  The shift puts back at every cell the heat the walls took, so the core accumulates it (winter: 31% of
  air cells above 300 K); it is kept to reproduce the earlier numbers, not as a plausible building.
"""

from __future__ import annotations

import sys

import numpy as np
from tqdm import tqdm

from sbdata.sim.simulator import Building, reset, step


def operational_spinup(
    building: Building,
    start_utc: float,
    days: float,
    policy,
    start_k: float = 294.0,
    seed: int = 0,
    progress: bool = False,
    snapshots: int = 1,
) -> tuple[np.ndarray, list[dict]]:
    """The (H, W) float32 grid field (K) at `start_utc` after `days` days of operation under `policy`;
    with `snapshots` > 1, the fields (snapshots, H, W) at `start_utc` and at each of the next days'
    same time, from one continuous run.

    The run starts uniform at `start_k`, `days` x 288 steps before `start_utc`, and steps the building
    with its own devices under `policy` (`sbdata.policies` signature: (obs, t_utc) -> actions in
    [-1, 1], mapped onto the building's 310-355 K / 285-300 K setpoint ranges). `seed` seeds the
    within-room shuffle. Also returns one row per simulated day: cost (USD), heating zone-steps and the
    air cells' mean, 1st and 99th percentile (K).
    """
    if days <= 0:
        raise ValueError(f"spin-up days must be > 0, got {days}")
    if building.fidelity != "grid":
        raise ValueError("a spin-up runs on the grid fidelity")
    spin = int(round(days * 86400.0 / building.dt))
    n_steps = spin + (snapshots - 1) * 288
    state = reset(building, start_utc - spin * building.dt, 1, start_k, seeds=[seed], n_steps=n_steps)
    fields = []
    air = building.floorplan.zone_id >= 0
    no_obs = np.zeros((1, 1))
    rows, cost, heating = [], 0.0, 0
    for k in tqdm(range(n_steps), disable=not progress, file=sys.stderr, unit="step", desc="operational spin-up"):
        a = np.asarray(policy(no_obs, state.t), np.float64)
        water = 310.0 + (a[:, 0] + 1.0) * 0.5 * 45.0
        air_k = 285.0 + (a[:, 1] + 1.0) * 0.5 * 15.0
        out = step(building, state, water, air_k)
        cost += float(out["electricity_cost_usd"][0] + out["gas_cost_usd"][0])
        heating += int(out["boiler_heating_request_count"][0])
        if k + 1 >= spin and (k + 1 - spin) % 288 == 0:
            fields.append(state.temp[0].copy())
        if (k + 1) % 288 == 0 or k + 1 == n_steps:
            cells = state.temp[0][air]
            rows.append(
                {
                    "day": len(rows) + 1,
                    "cost_usd": cost,
                    "heating_zone_steps": heating,
                    "air_mean_k": float(cells.mean()),
                    "air_p01_k": float(np.percentile(cells, 1)),
                    "air_p99_k": float(np.percentile(cells, 99)),
                }
            )
            cost, heating = 0.0, 0
    return (fields[0] if snapshots == 1 else np.stack(fields)), rows


def conditioned_spinup(
    building: Building,
    start_utc: float,
    days: float,
    hold_k: float,
    seed: int = 0,
    progress: bool = False,
) -> np.ndarray:
    """The (H, W) float32 grid field (K) at `start_utc` after `days` of conditioned spin-up at `hold_k`.

    The spin-up starts uniform at `hold_k`, `days` x 288 steps before `start_utc`, and runs at
    minimum action (310 K water, 285 K air) with the zone means reset to `hold_k` after each step.
    `seed` seeds the within-room shuffle.
    """
    if days <= 0:
        raise ValueError(f"spin-up days must be > 0, got {days}")
    n_steps = int(round(days * 86400.0 / building.dt))
    if building.fidelity != "grid":
        raise ValueError("a conditioned spin-up runs on the grid fidelity")
    state = reset(building, start_utc - n_steps * building.dt, 1, hold_k, seeds=[seed], n_steps=n_steps)
    hold = np.full((1, building.n_zones), hold_k)
    for _ in tqdm(range(n_steps), disable=not progress, file=sys.stderr, unit="step", desc="spin-up"):
        step(building, state, 310.0, 285.0)
        building.thermal.set_zone_means(state.temp, hold)
        state.zone_temp = building.thermal.zone_means(state.temp)
        state.t_rec = building.thermal.recirculation(state.temp, state.exo.outside_k[:, int(state.k[0])])
        state.mode[:] = 0
    return state.temp[0].copy()
