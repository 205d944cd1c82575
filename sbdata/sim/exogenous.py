"""Per-step inputs that no action changes, computed once per episode: time, weather, schedule, tariffs, occupants.

`exogenous(...)` returns an `Exogenous` of (B, N) arrays for the N steps of B episodes. The
simulator reads row `k` at step `k` instead of recomputing calendars, prices and occupancy every
step. Occupancy is sbsim's RandomizedArrivalDepartureOccupancy draw for draw: it only depends on
the sequence of query times and the seed, never on the HVAC, so the whole day is drawn at reset.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sbdata.sim import tariffs
from sbdata.sim.clock import local_fields
from sbdata.sim.config import OccupancyConfig, ScheduleConfig
from sbdata.sim.occupancy import event_probability
from sbdata.sim.physics import Physics
from sbdata.sim.schedule import comfort_mode, temperature_window
from sbdata.sim.weather import Weather

COMFORT_SOON_S = 3600.0  # observation feature comfort_mode_soon looks one hour ahead


@dataclass
class Exogenous:
    """Inputs of N steps for B episodes. Index k is step k (t_k -> t_{k+1}); `*_t` arrays have N + 1 columns."""

    t: np.ndarray  # (B, N+1) t_k, UTC epoch seconds
    outside_k: np.ndarray  # (B, N+1) T_inf(t_k), K
    comfort: np.ndarray  # (B, N+1) bool, schedule in comfort mode at t_k
    comfort_soon: np.ndarray  # (B, N+1) bool, at t_k + 1 h
    heat_sp_k: np.ndarray  # (B, N+1) thermostat heating setpoint at t_k, K
    cool_sp_k: np.ndarray  # (B, N+1)
    price_e: np.ndarray  # (B, N) electricity $/J over step k (priced at t_{k+1})
    price_g: np.ndarray  # (B, N) gas $/J
    co2_e: np.ndarray  # (B, N) electricity kg CO2/J
    occupancy_obs: np.ndarray  # (B, N+1, Z) uint8: occupants the observation at t_k reports
    occupancy_reward: np.ndarray  # (B, N, Z) uint8: occupants at t_{k+1}, for the reward

    @property
    def n_steps(self) -> int:
        return self.price_e.shape[1]

    def rows(self, index: np.ndarray) -> Exogenous:
        """The episodes `index` (an int array or mask over B)."""
        return Exogenous(**{k: v[index] for k, v in vars(self).items()})

    def set_rows(self, index: np.ndarray, other: Exogenous) -> None:
        """Overwrite episodes `index` with `other`'s (same N)."""
        for k, v in vars(self).items():
            v[index] = getattr(other, k)


def _fields(t: np.ndarray, tz: str) -> dict[str, np.ndarray]:
    """`local_fields` of a (B, M) array of times, computed once per distinct time."""
    unique, inverse = np.unique(t, return_inverse=True)
    f = local_fields(unique, tz)
    return {k: v[inverse].reshape(t.shape) for k, v in f.items()}


def exogenous(
    start_utc: np.ndarray,
    n_steps: int,
    dt: float,
    weather: Weather,
    schedule: ScheduleConfig,
    occupancy: OccupancyConfig,
    n_zones: int,
    physics: Physics,
    occupancy_seeds: list[int],
) -> Exogenous:
    """Exogenous inputs of episodes starting at `start_utc` (B,), each `n_steps` steps of `dt` s."""
    start = np.asarray(start_utc, np.float64).reshape(-1)
    t = start[:, None] + dt * np.arange(n_steps + 1)[None, :]
    # Every calendar quantity is computed once per distinct time: a batch usually shares one clock.
    u, inv = np.unique(t, return_inverse=True)
    inv = inv.reshape(t.shape)
    comfort_u = comfort_mode(u, schedule)
    heat_u, cool_u = temperature_window(comfort_u, schedule)
    soon_u = comfort_mode(u + COMFORT_SOON_S, schedule)
    f = _fields(u, "UTC" if physics.utc_tariff_clock else schedule.time_zone)
    price_e_u = tariffs.electricity_usd_per_j(f["hour"], f["work_day"])
    price_g_u = tariffs.gas_usd_per_j(f["month"])
    co2_e_u = tariffs.electricity_co2_kg_per_j(f["hour"])
    outside_u = np.asarray(weather.temperature(u), np.float64)
    after = inv[:, 1:]  # prices are read at the end of each step
    obs, rew = occupancy_trace(t, dt, occupancy, n_zones, occupancy_seeds, physics.occupancy_double_query)
    return Exogenous(
        t=t,
        outside_k=outside_u[inv],
        comfort=comfort_u[inv],
        comfort_soon=soon_u[inv],
        heat_sp_k=heat_u[inv],
        cool_sp_k=cool_u[inv],
        price_e=price_e_u[after],
        price_g=price_g_u[after],
        co2_e=co2_e_u[after],
        occupancy_obs=obs,
        occupancy_reward=rew,
    )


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
    f = _fields(times, cfg.time_zone)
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
