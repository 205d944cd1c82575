"""sbsim's RandomizedArrivalDepartureOccupancy (spec §5), draw for draw, for B buildings at once.

Every zone holds `occupants_per_zone` occupants, each AWAY or WORK. A *query* at time t steps every
occupant once, zone by zone in sbsim's order: on a non-work day -> AWAY; AWAY and the local hour in
[earliest, latest] arrival -> one uniform draw, arrive if < p_a; WORK and local hour >= earliest
departure -> one draw, leave if < p_d. All occupants of a building share one
`numpy.random.RandomState(seed)`, so the same calls give sbsim's exact sequence. Occupancy never
depends on the HVAC, so `occupancy_trace` draws a whole episode at once.
"""

from __future__ import annotations

import numpy as np

from sbdata.sim.clock import local_fields_of
from sbdata.sim.config import OccupancyConfig


def event_probability(start_hour: int, end_hour: int, step_s: float) -> float:
    """sbsim's per-query event probability: 1 / (half the number of steps in the window)."""
    return 1.0 / ((end_hour - start_hour) * 3600.0 / step_s / 2.0)


def occupancy_trace(
    t: np.ndarray,
    dt: float,
    cfg: OccupancyConfig,
    n_zones: int,
    seeds: list[int],
    double_query: bool,
) -> tuple[np.ndarray, np.ndarray]:
    """Occupants per zone for the observation and the reward of every step; (B, N+1, Z), (B, N, Z) uint8.

    t: (B, N+1) step times. With `double_query` (sbsim) the queries run at t_0 - dt (reset), then
    t_k (observation) and t_{k+1} (reward) for each step; otherwise only t_{k+1}, reported by both.
    Each building has its own `numpy.random.RandomState(seed)`; draws follow sbsim's order.
    """
    b, n1 = t.shape
    n = n1 - 1
    if len(seeds) != b:
        raise ValueError(f"need one occupancy seed per episode: got {len(seeds)} for {b}")
    if double_query:
        times = np.concatenate([t[:, :1] - dt, np.repeat(t[:, :-1], 2, axis=1)], axis=1)
        times[:, 2::2] = t[:, 1:]
    else:
        times = t[:, 1:]
    counts = _run_queries(times, dt, cfg, n_zones, seeds)
    if double_query:
        obs = np.concatenate([counts[:, :1], counts[:, 1::2]], axis=1)
        return obs, counts[:, 2::2]
    obs = np.concatenate([np.zeros((b, 1, n_zones), np.uint8), counts], axis=1)
    return obs[:, : n + 1], counts


def _run_queries(times: np.ndarray, dt: float, cfg: OccupancyConfig, n_zones: int, seeds: list[int]) -> np.ndarray:
    """Occupants per zone after each query (B, Q, Z) uint8; vectorised over buildings, draw for draw."""
    b, q = times.shape
    per = cfg.occupants_per_zone
    f = local_fields_of(times, cfg.time_zone)
    work_day, hour = f["work_day"], f["hour"]
    arriving = work_day & (hour >= cfg.earliest_arrival_hour) & (hour <= cfg.latest_arrival_hour)
    leaving = work_day & (hour >= cfg.earliest_departure_hour)
    p_a = event_probability(cfg.earliest_arrival_hour, cfg.latest_arrival_hour, dt)
    p_d = event_probability(cfg.earliest_departure_hour, cfg.latest_departure_hour, dt)
    rngs = [np.random.RandomState(s) for s in seeds]
    chunk = 64 * n_zones * per
    buffer = np.stack([r.random_sample(chunk) for r in rngs])
    used = np.zeros(b, np.int64)
    work = np.zeros((b, n_zones * per), bool)
    out = np.zeros((b, q, n_zones), np.uint8)
    rows = np.arange(b)[:, None]
    for j in range(q):
        off = ~work_day[:, j]
        if off.any():
            work[off] = False
        arr, lea = arriving[:, j], leaving[:, j]
        if arr.any() or lea.any():
            draws = (~work & arr[:, None]) | (work & lea[:, None])
            n_draws = draws.sum(axis=1)
            if (used + n_draws > buffer.shape[1]).any():
                # A RandomState's stream is the same however it is split into calls: drawing ahead is exact.
                buffer = np.concatenate([buffer, np.stack([r.random_sample(chunk) for r in rngs])], axis=1)
            index = used[:, None] + np.cumsum(draws, axis=1) - 1
            u = buffer[rows, np.clip(index, 0, buffer.shape[1] - 1)]
            work = np.where(draws, np.where(work, ~(u < p_d), u < p_a), work)
            used += n_draws
        out[:, j] = work if per == 1 else work.reshape(b, n_zones, per).sum(axis=2)
    return out
