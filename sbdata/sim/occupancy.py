"""sbsim's RandomizedArrivalDepartureOccupancy (spec §5), draw for draw, batched over B buildings.

Every zone holds `occupants_per_zone` occupants, each AWAY or WORK. A *query* at time t steps every
occupant once, zone by zone in sbsim's order: on a non-work day -> AWAY; AWAY and the local hour in
[earliest, latest] arrival -> one uniform draw, arrive if < p_a; WORK and local hour >= earliest
departure -> one draw, leave if < p_d. All occupants of a building share one
`numpy.random.RandomState(seed)`, so the same calls give sbsim's exact sequence.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sbdata.sim.clock import local_fields
from sbdata.sim.config import OccupancyConfig


@dataclass
class OccupancyState:
    """Per building: who is at work (B, zones * occupants) and the shared random state."""

    at_work: np.ndarray
    rngs: list[np.random.RandomState]

    def copy(self) -> OccupancyState:
        rngs = []
        for r in self.rngs:
            c = np.random.RandomState()
            c.set_state(r.get_state())
            rngs.append(c)
        return OccupancyState(self.at_work.copy(), rngs)


def event_probability(start_hour: int, end_hour: int, step_s: float) -> float:
    """sbsim's per-query event probability: 1 / (half the number of steps in the window)."""
    return 1.0 / ((end_hour - start_hour) * 3600.0 / step_s / 2.0)


def new_occupancy(cfg: OccupancyConfig, n_zones: int, seeds: list[int]) -> OccupancyState:
    """Everyone AWAY, one RandomState per building seeded with `seeds[b]`."""
    return OccupancyState(
        np.zeros((len(seeds), n_zones * cfg.occupants_per_zone), bool),
        [np.random.RandomState(s) for s in seeds],
    )


def query(state: OccupancyState, t_utc: np.ndarray, cfg: OccupancyConfig, step_s: float) -> np.ndarray:
    """Step every occupant at time `t_utc` (B,) and return occupants per zone, (B, zones) float."""
    f = local_fields(t_utc, cfg.time_zone)
    p_arrive = event_probability(cfg.earliest_arrival_hour, cfg.latest_arrival_hour, step_s)
    p_depart = event_probability(cfg.earliest_departure_hour, cfg.latest_departure_hour, step_s)
    for b, rng in enumerate(state.rngs):
        work = state.at_work[b]
        if not f["work_day"][b]:
            work[:] = False
            continue
        hour = f["hour"][b]
        arriving = cfg.earliest_arrival_hour <= hour <= cfg.latest_arrival_hour
        leaving = hour >= cfg.earliest_departure_hour
        draws = (~work & arriving) | (work & leaving)
        idx = np.flatnonzero(draws)
        if len(idx) == 0:
            continue
        u = rng.random_sample(len(idx))
        away = ~work[idx]
        work[idx] = np.where(away, u < p_arrive, ~(u < p_depart))
    n = state.at_work.shape[1] // cfg.occupants_per_zone
    return state.at_work.reshape(len(state.rngs), n, cfg.occupants_per_zone).sum(axis=2).astype(np.float64)
