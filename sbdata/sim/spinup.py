"""Reset temperature fields: a *conditioned spin-up* of the grid, standing in for sbsim's `reset_temps.npy`.

sbsim starts SB1 from a stored grid field that is not public (spec §1.4, §2.7). A uniform field is
not what a building in service looks like: its envelope and the air near it carry the gradient of
days of operation. `conditioned_spinup` builds such a field. It runs the grid for `days` days
before the scenario start under the scenario's weather, with the HVAC at minimum action and an
ideal zone controller that, after every step, shifts each zone's air cells so that the zone mean
is back at `hold_k`. The field it ends with has every zone mean at `hold_k` and the walls and
near-wall air in the state that holding them there for `days` days leaves behind.
"""

from __future__ import annotations

import sys

import numpy as np
from tqdm import tqdm

from sbdata.sim.simulator import Building, reset, step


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
