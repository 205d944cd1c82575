"""Run the SB1 simulator for whole days under a fixed setpoint policy and total up each day.

A policy maps an array of UTC epoch seconds to native setpoints `(water_k, air_k)`: the boiler's
supply-water setpoint and the air handler's supply-air heating setpoint, both in K.
`run_simulation` builds one building from a `SimulationConfig`, steps it 288 times (300 s each)
per day and returns per-day totals: costs in USD, carbon in kg CO2, energy in kWh and comfort as
the percentage of occupied zone-steps outside the thermostat window.
"""

from __future__ import annotations

import dataclasses
import math
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from datetime import UTC, datetime
from functools import partial
from types import MappingProxyType
from zoneinfo import ZoneInfo

import numpy as np
from tqdm import tqdm

from sbdata.sim.errors import WeatherError
from sbdata.sim.inputs.clock import iso_utc, local_fields, parse_time
from sbdata.sim.inputs.exogenous import sky_cover_pct
from sbdata.sim.inputs.weather import ReplayWeather, SinusoidWeather, Weather
from sbdata.sim.plan.floorplan import FloorPlan, load_plan
from sbdata.sim.plan.plan_generator import generate_sb1_plan
from sbdata.sim.simulator import Building, check_setpoints, make_building, reset, step

TIME_ZONE = "US/Pacific"
STEP_S = 300.0
STEPS_PER_DAY = 288
J_PER_KWH = 3.6e6

Policy = Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]]


# --- Policies: UTC epoch seconds (N,) -> (water_k (N,), air_k (N,)) ---------------------------------


def min_action(t_utc: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The least heating the devices allow here: 310 K supply water, 285 K supply air."""
    t = np.atleast_1d(np.asarray(t_utc, np.float64))
    return np.full(t.shape, 310.0), np.full(t.shape, 285.0)


def schedule(t_utc: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Occupied hours (Mon-Fri 06:00-19:00 US/Pacific): 350 K water / 292 K air; else 315 K / 285 K."""
    t = np.atleast_1d(np.asarray(t_utc, np.float64))
    f = local_fields(t, TIME_ZONE)
    on = (f["weekday"] < 5) & (f["hour"] >= 6) & (f["hour"] < 19)
    return np.where(on, 350.0, 315.0), np.where(on, 292.0, 285.0)


def constant(t_utc: np.ndarray, water_k: float, air_k: float) -> tuple[np.ndarray, np.ndarray]:
    """The same setpoints at every step: `water_k` and `air_k` (K)."""
    t = np.atleast_1d(np.asarray(t_utc, np.float64))
    return np.full(t.shape, float(water_k)), np.full(t.shape, float(air_k))


POLICIES: MappingProxyType[str, Callable[..., tuple[np.ndarray, np.ndarray]]] = MappingProxyType(
    {"min-action": min_action, "schedule": schedule, "constant": constant}
)
"""Policy name -> function of time; `constant` also takes `water_k`, `air_k` (bind them with `make_policy`)."""


def make_policy(name: str, water_k: float | None = None, air_k: float | None = None) -> Policy:
    """The policy `name` as a function of UTC epoch seconds; `constant` needs `water_k` and `air_k` (K).

    Raises `ValueError` for an unknown name, for missing or stray `water_k` / `air_k`, and
    (as `SetpointError`) for setpoints the devices do not accept (NaN, out of range).
    """
    if name not in POLICIES:
        raise ValueError(f"unknown policy {name!r}: allowed policies are {', '.join(POLICIES)}")
    given = [n for n, v in (("water", water_k), ("air", air_k)) if v is not None]
    if name != "constant":
        if given:
            raise ValueError(
                f"policy {name!r} chooses its own setpoints; --{' and --'.join(given)} only apply to 'constant'"
            )
        return POLICIES[name]
    missing = [n for n, v in (("water", water_k), ("air", air_k)) if v is None]
    if missing:
        raise ValueError(
            f"policy 'constant' needs both setpoints: missing --{' and --'.join(missing)} "
            "(water: boiler supply water, K; air: AHU supply air, K)"
        )
    check_setpoints(np.array([water_k], np.float64), np.array([air_k], np.float64), 1)
    return partial(constant, water_k=float(water_k), air_k=float(air_k))


# --- Configuration and results ---------------------------------------------------------------------


@dataclass(frozen=True)
class SimulationConfig:
    """One simulation run. Temperatures in K, times as ISO 8601 (naive = US/Pacific local time).

    Plan: `plan_path` (an sbsim `.npy` plan) or, when None, the generated SB1-like plan at
    `plan_scale` (linear factor, 1.0 = full size) with `plan_seed`. Weather: `weather_csv` (sbsim
    format: `Time` YYYYMMDD-HHMM UTC, `TempF`) or, when None, sbsim's sinusoid from
    `sinusoid_k[0]` at midnight to `sinusoid_k[1]` at noon on `sinusoid_clock` ("local" or "utc").
    `steps`, when set, overrides `days` x 288 steps of 300 s.
    """

    plan_path: str | None = None
    plan_scale: float = 1.0
    plan_seed: int = 0
    weather_csv: str | None = None
    sinusoid_k: tuple[float, float] = (288.15, 293.15)
    sinusoid_clock: str = "local"
    start: str = "2023-07-06T00:00"
    days: int = 1
    steps: int | None = None
    policy: str = "min-action"
    water_k: float | None = None
    air_k: float | None = None
    initial_temp_k: float = 294.0
    physics: str = "sbsim"
    shuffle_seed: int = 0

    @property
    def n_steps(self) -> int:
        return self.steps if self.steps is not None else self.days * STEPS_PER_DAY

    def validate(self) -> None:
        """Raise `ValueError` naming the first bad field."""
        if isinstance(self.days, bool) or not isinstance(self.days, int) or self.days < 1:
            raise ValueError(f"days must be a whole number >= 1, got {self.days!r}")
        if self.steps is not None and (
            isinstance(self.steps, bool) or not isinstance(self.steps, int) or self.steps < 1
        ):
            raise ValueError(f"steps must be a whole number >= 1, got {self.steps!r}")
        if not (math.isfinite(self.initial_temp_k) and 200.0 <= self.initial_temp_k <= 350.0):
            raise ValueError(f"initial temperature must be a finite value in [200, 350] K, got {self.initial_temp_k!r}")
        if self.plan_path is None and not (math.isfinite(self.plan_scale) and self.plan_scale > 0):
            raise ValueError(f"plan scale must be a positive finite number, got {self.plan_scale!r}")
        if self.shuffle_seed < 0:
            raise ValueError(f"shuffle seed must be >= 0, got {self.shuffle_seed!r}")

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


@dataclass
class SimulationResult:
    """Per-day totals of one run (see `DAY_FIELDS` for keys and units) and what is needed to render it."""

    config: SimulationConfig
    days: list[dict]
    total: dict
    n_steps: int
    start_utc: float
    floorplan: FloorPlan = field(repr=False)
    final_zone_temp_k: np.ndarray = field(repr=False)
    render_step: int | None = None
    render_grid_k: np.ndarray | None = field(default=None, repr=False)  # (H, W) K
    render_time_utc: float | None = None
    wall_time_s: float = 0.0

    def to_json_dict(self) -> dict:
        """A JSON-ready dict: the config, the building, the per-day totals and the run total (no wall time)."""
        fp = self.floorplan
        return {
            "config": self.config.to_dict(),
            "building": {
                "shape_cells": list(fp.shape),
                "cell_size_m": fp.cell_size_m,
                "zones": fp.n_zones,
                "floor_area_m2": fp.floor_area_m2,
                "calibrated": False,
                "note": "an uncalibrated building (this plan, a uniform initial temperature): not the calibrated "
                "scenarios that `sbdata floor`, the datasets and the trainers run",
            },
            "start_utc": iso_utc(self.start_utc),
            "steps": self.n_steps,
            "step_s": STEP_S,
            "days": self.days,
            "total": self.total,
        }


DAY_FIELDS = {
    "electricity_cost_usd": "true electricity cost, USD",
    "electricity_cost_capped_usd": "electricity cost with sbsim's 160 kW reward cap, USD",
    "gas_cost_usd": "natural-gas cost, USD",
    "total_cost_usd": "true electricity + gas cost, USD",
    "co2_kg": "carbon emitted by electricity and gas, kg CO2",
    "comfort_violation_pct": "occupied zone-steps outside the thermostat window, % of occupied zone-steps",
    "fan_kwh": "AHU blower electricity, kWh",
    "ahu_thermal_kwh": "AHU heating/cooling |q_ahu|, kWh",
    "pump_kwh": "boiler pump electricity, kWh",
    "boiler_gas_kwh": "boiler natural gas, kWh",
    "mean_iterations": "mean Jacobi iterations per step",
    "mean_zone_temp_k": "mean zone air temperature over steps and zones, K",
}
"""Keys of each per-day total, with units."""


# --- Running ---------------------------------------------------------------------------------------


def load_weather(config: SimulationConfig) -> Weather:
    """The weather the config names: the CSV replay or the sinusoid (K)."""
    if config.weather_csv is not None:
        return ReplayWeather.from_csv(config.weather_csv)
    low, high = (float(v) for v in config.sinusoid_k)
    return SinusoidWeather(low, high, clock=config.sinusoid_clock, time_zone=TIME_ZONE)


def load_floor_plan(config: SimulationConfig) -> np.ndarray:
    """The plan the config names: the `.npy` file or the generated SB1-like plan (0 air, 1 wall, 2 exterior)."""
    if config.plan_path is not None:
        return load_plan(config.plan_path)
    return generate_sb1_plan(seed=config.plan_seed, scale=config.plan_scale)


def parse_start(value: str) -> float:
    """Epoch seconds of an ISO 8601 start time; naive times are US/Pacific local time."""
    try:
        return parse_time(value, TIME_ZONE)
    except (ValueError, TypeError) as exc:
        raise ValueError(f"start time {value!r} is not an ISO 8601 time such as 2023-07-06T00:00: {exc}") from exc


def local_iso(t_utc: float) -> str:
    """`YYYY-MM-DD HH:MM TZ` of an epoch second in US/Pacific."""
    return datetime.fromtimestamp(float(t_utc), UTC).astimezone(ZoneInfo(TIME_ZONE)).strftime("%Y-%m-%d %H:%M %Z")


def build(config: SimulationConfig) -> tuple[Building, float]:
    """The building and start time (epoch seconds) of `config`, with the weather checked to cover the run."""
    config.validate()
    start = parse_start(config.start)
    weather = load_weather(config)
    times = start + STEP_S * np.arange(config.n_steps + 1)
    try:
        weather.temperature(times)
    except WeatherError as exc:
        raise WeatherError(
            f"the weather does not cover the simulated period {iso_utc(times[0])} to {iso_utc(times[-1])}: {exc}"
        ) from exc
    building = make_building(load_floor_plan(config), weather, physics=config.physics)
    if building.physics.solar_gains:  # the sun of each step, at its middle, under the file's sky cover
        try:
            sky_cover_pct(weather, times[:-1] + 0.5 * STEP_S, building.solar)
        except WeatherError as exc:
            raise WeatherError(
                f"the sky cover does not cover the simulated period {iso_utc(times[0])} to {iso_utc(times[-1])}: {exc}"
            ) from exc
    if building.dt != STEP_S:
        raise ValueError(f"the building's time step is {building.dt} s; this runner assumes {STEP_S} s")
    return building, start


class _DayTotals:
    """Running sums of one day's step outputs (building 0 of the batch)."""

    def __init__(self, start_utc: float) -> None:
        self.start_utc = start_utc
        self.steps = 0
        self.sums = dict.fromkeys(
            (
                "electricity_cost_usd",
                "electricity_cost_capped_usd",
                "gas_cost_usd",
                "co2_kg",
                "blower_j",
                "ahu_j",
                "pump_j",
                "gas_j",
                "iterations",
                "zone_temp_k",
            ),
            0.0,
        )
        self.violations = 0
        self.occupied = 0
        self.zone_count = 0

    def add(self, out: dict[str, np.ndarray], dt: float) -> None:
        s = self.sums
        for key in ("electricity_cost_usd", "electricity_cost_capped_usd", "gas_cost_usd", "co2_kg"):
            s[key] += float(out[key][0])
        s["blower_j"] += float(out["blower_power_w"][0]) * dt
        s["ahu_j"] += abs(float(out["q_ahu_w"][0])) * dt
        s["pump_j"] += float(out["pump_power_w"][0]) * dt
        s["gas_j"] += float(out["boiler_gas_w"][0]) * dt
        s["iterations"] += float(out["iterations"][0])
        zone = out["zone_temp_post"][0]
        s["zone_temp_k"] += float(zone.sum())
        self.zone_count += zone.size
        self.violations += int(out["comfort_violations"][0])
        self.occupied += int(out["occupied_zones"][0])
        self.steps += 1

    def merge(self, other: _DayTotals) -> None:
        for key, value in other.sums.items():
            self.sums[key] += value
        self.violations += other.violations
        self.occupied += other.occupied
        self.zone_count += other.zone_count
        self.steps += other.steps

    def row(self) -> dict:
        s = self.sums
        return {
            "start_local": local_iso(self.start_utc),
            "steps": self.steps,
            "electricity_cost_usd": s["electricity_cost_usd"],
            "electricity_cost_capped_usd": s["electricity_cost_capped_usd"],
            "gas_cost_usd": s["gas_cost_usd"],
            "total_cost_usd": s["electricity_cost_usd"] + s["gas_cost_usd"],
            "co2_kg": s["co2_kg"],
            "comfort_violation_pct": 100.0 * self.violations / self.occupied if self.occupied else 0.0,
            "occupied_zone_steps": self.occupied,
            "fan_kwh": s["blower_j"] / J_PER_KWH,
            "ahu_thermal_kwh": s["ahu_j"] / J_PER_KWH,
            "pump_kwh": s["pump_j"] / J_PER_KWH,
            "boiler_gas_kwh": s["gas_j"] / J_PER_KWH,
            "mean_iterations": s["iterations"] / self.steps if self.steps else 0.0,
            "mean_zone_temp_k": s["zone_temp_k"] / self.zone_count if self.zone_count else float("nan"),
        }


def run_simulation(
    config: SimulationConfig,
    render_step: int | None = None,
    progress: bool = False,
) -> SimulationResult:
    """Simulate `config` and total each day (288 steps of 300 s; a shorter last chunk if `steps` says so).

    render_step: keep the temperature grid (K) after this many steps (0 = the initial grid,
    `config.n_steps` = the last). progress: show a tqdm bar on stderr.
    Raises `SimulationError` / `ValueError` subclasses naming the bad input.
    """
    policy = make_policy(config.policy, config.water_k, config.air_k)
    n_steps = config.n_steps
    if render_step is not None and not (0 <= render_step <= n_steps):
        raise ValueError(f"render step {render_step} is outside the run: it must be in [0, {n_steps}]")
    clock = time.perf_counter()
    building, start = build(config)
    state = reset(
        building, start, batch=1, initial_temp=config.initial_temp_k, seeds=[config.shuffle_seed], n_steps=n_steps
    )
    grid = state.temp[0].copy() if render_step == 0 else None

    days: list[_DayTotals] = []
    last_zone = np.full(building.n_zones, np.nan)
    with tqdm(total=n_steps, disable=not progress, file=sys.stderr, unit="step", desc="simulating") as bar:
        for k in range(n_steps):
            if k % STEPS_PER_DAY == 0:
                days.append(_DayTotals(float(state.t[0])))
            water, air = policy(state.t)
            out = step(building, state, water, air)
            days[-1].add(out, building.dt)
            last_zone = out["zone_temp_post"][0]
            if render_step == k + 1:
                grid = state.temp[0].copy()
            bar.update(1)

    total = _DayTotals(start)
    for day in days:
        total.merge(day)
    rows = [{"day": i + 1, **d.row()} for i, d in enumerate(days)]
    return SimulationResult(
        config=config,
        days=rows,
        total=total.row(),
        n_steps=n_steps,
        start_utc=start,
        floorplan=building.floorplan,
        final_zone_temp_k=np.array(last_zone, np.float64),
        render_step=render_step,
        render_grid_k=grid,
        render_time_utc=None if render_step is None else start + render_step * STEP_S,
        wall_time_s=time.perf_counter() - clock,
    )
