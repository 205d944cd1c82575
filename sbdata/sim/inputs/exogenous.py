"""Per-step inputs that no action changes, computed once per episode: time, weather, schedule, tariffs, occupants.

`exogenous(...)` returns an `Exogenous` of (B, N) arrays for the N steps of B episodes. The
simulator reads row `k` at step `k` instead of recomputing calendars, prices and occupancy every
step. Occupancy is sbsim's RandomizedArrivalDepartureOccupancy draw for draw: it only depends on
the sequence of query times and the seed, never on the HVAC, so the whole day is drawn at reset.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from sbdata.sim.config import GainsConfig, OccupancyConfig, ScheduleConfig
from sbdata.sim.costs import tariffs
from sbdata.sim.errors import WeatherError
from sbdata.sim.inputs.clock import local_fields
from sbdata.sim.inputs.gains import internal_gains
from sbdata.sim.inputs.occupancy import occupancy_trace
from sbdata.sim.inputs.schedule import comfort_mode, temperature_window
from sbdata.sim.inputs.solar import SolarConfig, cloud_cover_at, solar_gains_w
from sbdata.sim.inputs.weather import Weather
from sbdata.sim.physics import Physics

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
    gains_w: np.ndarray | None = None  # (B, N, Z) internal heat into each zone's air over step k (W)
    gains_electricity_w: np.ndarray | None = None  # (B, N) lighting and plug loads over step k (W)

    @property
    def n_steps(self) -> int:
        return self.price_e.shape[1]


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
    gains: GainsConfig | None = None,
    zone_area_m2: np.ndarray | None = None,
    solar: tuple[SolarConfig, np.ndarray] | None = None,
) -> Exogenous:
    """Exogenous inputs of episodes starting at `start_utc` (B,), each `n_steps` steps of `dt` s; with `gains`,
    the internal gains of zones of floor area `zone_area_m2` (Z,) m2 too (their occupants: the reward's); with
    `solar` (its configuration and the zones' (Z, 4) window areas, m2), the sun through the windows, at the
    middle of each step, under the weather's sky cover where it has one (`sky_cover_pct`)."""
    start = np.asarray(start_utc, np.float64).reshape(-1)
    t = start[:, None] + dt * np.arange(n_steps + 1)[None, :]
    # Every calendar quantity is computed once per distinct time: a batch usually shares one clock.
    if (start == start[0]).all():  # one clock: its N + 1 times, sorted and distinct (dt > 0)
        u, inv = t[0], np.broadcast_to(np.arange(t.shape[1]), t.shape)
    else:
        u, inv = np.unique(t, return_inverse=True)
        inv = inv.reshape(t.shape)
    comfort_u = comfort_mode(u, schedule)
    heat_u, cool_u = temperature_window(comfort_u, schedule)
    soon_u = comfort_mode(u + COMFORT_SOON_S, schedule)
    f = local_fields(u, "UTC" if physics.utc_tariff_clock else schedule.time_zone)
    price_e_u = tariffs.electricity_usd_per_j(f["hour"], f["work_day"])
    price_g_u = tariffs.gas_usd_per_j(f["month"])
    co2_e_u = tariffs.electricity_co2_kg_per_j(f["hour"])
    outside_u = np.asarray(weather.temperature(u), np.float64)
    after = inv[:, 1:]  # prices are read at the end of each step
    obs, rew = occupancy_trace(t, dt, occupancy, n_zones, occupancy_seeds, physics.occupancy_double_query)
    heat = electricity = None
    if gains is not None:
        heat, electricity = internal_gains(
            t[:, :-1], rew, occupancy.occupants_per_zone, zone_area_m2, gains, schedule.time_zone
        )
    if solar is not None:
        mid = t[:, :-1] + 0.5 * dt
        times, where = np.unique(mid, return_inverse=True)
        cfg, cover = solar[0], sky_cover_pct(weather, times, solar[0])
        if cover is not None:
            cfg = dataclasses.replace(cfg, cloud_model="linear")
        sun = solar_gains_w(times, solar[1], cfg, cover)[where.reshape(mid.shape)]  # (B, N, Z)
        heat = sun if heat is None else heat + sun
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
        gains_w=heat,
        gains_electricity_w=electricity,
    )


def sky_cover_pct(weather: Weather, times_utc: np.ndarray, solar: SolarConfig) -> np.ndarray | None:
    """The weather's sky cover (%) at `times_utc` when `solar.weather_sky_cover` and the weather has one
    (`ReplayWeather.sky_cover`), else None; a `WeatherError` ("irradiance data do not cover the run: ...",
    naming the samples' span) where it does not cover every time."""
    samples = getattr(weather, "sky_cover", None)
    if not solar.weather_sky_cover or samples is None:
        return None
    source = getattr(weather, "source", "")
    if len(samples[0]) < 2:
        raise WeatherError(
            f"irradiance data do not cover the run: the sky cover of {source!r} has {len(samples[0])} valid "
            "SkyCoverage values (at least 2 are needed)"
        )
    return cloud_cover_at(times_utc, samples[0], samples[1], source=source)
