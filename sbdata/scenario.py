"""`Scenario`: the frozen settings of one experiment (building, weather, days, physics, bounds and reset field),
with the keys that name its plan, reset field and zone network. The named ones are in `sbdata.scenarios`."""

from __future__ import annotations

import dataclasses
import hashlib
from dataclasses import dataclass
from datetime import date, timedelta
from pathlib import Path

import numpy as np

from sbdata.sim.inputs.clock import parse_time
from sbdata.sim.inputs.weather import DailyWeather, ReplayWeather, SinusoidWeather, Weather
from sbdata.sim.plan.plan_generator import SB1Layout, generate_sb1_plan
from sbdata.sim.profiles import get_profile

TIME_ZONE = "US/Pacific"
STEPS_PER_DAY = 288


class ScenarioError(ValueError):
    """An unknown scenario or a setting a scenario cannot take."""


@dataclass(frozen=True)
class Scenario:
    """One experiment setting. Temperatures in K; `start_local` is ISO 8601 in US/Pacific."""

    name: str
    description: str
    start_local: str
    sinusoid_k: tuple[float, float]  # outdoor low at local midnight, high at local noon
    days: int = 1
    weather_csv: str | None = None  # an sbsim-format replay file instead of the sinusoid
    weather_model: str = "sinusoid"  # "sinusoid" (every day alike) or "daily" (`DailyWeather` around it)
    weather_seed: int = 0  # the daily model's draws
    run_start: str | None = None  # reset fields from one continuous run of the building from this local date
    run_days: int = 0  # days that run covers (after its spin-up); the scenario's days lie within it
    sample_days: int = 0  # > 0: each episode starts on one of the run's first `sample_days` days
    held_out_every: int = 4  # of the sampled days, every n-th (the n-th, 2n-th, ...) is held out
    zone_network: str | None = None  # run the zone network fitted for this scenario (one of the same run)
    zone_modes: int = 0  # modes a zone the zone network's state carries (`sbdata fit-zone --modes`); 0: node means only
    # "network": the fitted zone network; "projected": the grid's own system projected onto nodes and modes
    # (`sbdata.sim.thermal.projection`, `sbdata fit-zone --projected`; realistic day-sampling runs)
    zone_model: str = "network"
    physics: str = "sbsim"
    plan_seed: int = 0
    plan_scale: float = 1.0
    calibrated: bool = True
    end_office_width_m: float = 10.0  # calibrated plan layout
    reset: str = "operational"  # calibrated reset field: "operational" or "conditioned" (sbdata 0.1's)
    spinup_policy: str = "schedule"  # operational: the rule policy the building ran before the start
    spinup_days: float = 14.0  # operational: days of operation before the start
    spinup_start_k: float = 294.0  # operational: the uniform field the operation starts from
    spinup_hold_k: float = 296.0  # conditioned: the zone mean the ideal controller holds
    conditioned_days: float = 3.0  # conditioned: days of the conditioned spin-up
    uniform_reset_k: float = 294.0  # uncalibrated reset field
    water_bounds_k: tuple[float, float] = (310.0, 355.0)
    air_bounds_k: tuple[float, float] = (285.0, 300.0)
    evaluation_seed: int = 17321  # sbsim's occupancy seed: the evaluation day's occupants
    reward_max_electricity_w: float = 160_000.0  # the reward's C2/C3 cap and scale (sbsim's 160 kW)
    # The constrained floor's comfort limit: % of occupied zone-steps outside the comfort band; None: the schedule's
    # on the same day (sbsim's building, where no policy can hold comfort)
    comfort_limit_pct: float | None = None

    @property
    def start_utc(self) -> float:
        return parse_time(self.start_local, TIME_ZONE)

    @property
    def n_steps(self) -> int:
        return self.days * STEPS_PER_DAY

    def replace(self, **changes) -> Scenario:
        """A copy with some fields changed; unknown names raise `ScenarioError` naming them."""
        unknown = set(changes) - {f.name for f in dataclasses.fields(self)}
        if unknown:
            raise ScenarioError(f"unknown scenario settings {sorted(unknown)}")
        return dataclasses.replace(self, **changes)

    def layout(self) -> SB1Layout:
        return SB1Layout(end_office_width_m=self.end_office_width_m if self.calibrated else None)

    def plan(self) -> np.ndarray:
        """The generated plan at the physics profile's cell size (0.1 m for sbsim's, 0.2 m for the realistic)."""
        cell = get_profile(self.physics).building.cell_size_m
        return generate_sb1_plan(self.plan_seed, self.plan_scale, cell_size_m=cell, layout=self.layout())

    def weather_key(self) -> str:
        """Names the weather: a replay file by the sha256 of its bytes (not its path), the daily model by
        its range and seed, the sinusoid by its range (K)."""
        if self.weather_csv is not None:
            try:
                digest = hashlib.sha256(Path(self.weather_csv).read_bytes()).hexdigest()
            except OSError as exc:
                raise ScenarioError(f"weather file {self.weather_csv!r} cannot be read: {exc}") from exc
            return f"replay-{digest[:12]}"
        if self.weather_model == "daily":
            return f"daily{self.sinusoid_k[0]:g}-{self.sinusoid_k[1]:g}-seed{self.weather_seed}"
        return f"sin{self.sinusoid_k[0]:g}-{self.sinusoid_k[1]:g}"

    def weather(self) -> Weather:
        if self.weather_csv is not None:
            return ReplayWeather.from_csv(self.weather_csv)
        if self.weather_model == "daily":
            return DailyWeather(*self.sinusoid_k, seed=self.weather_seed, time_zone=TIME_ZONE)
        return SinusoidWeather(*self.sinusoid_k, clock="local", time_zone=TIME_ZONE)

    # --- days: a continuous run, its days, and the days episodes are drawn from -------------------------

    def run_dates(self) -> list[str]:
        """The local dates (ISO) of the continuous run, or [] when the scenario has its own spin-up."""
        if self.run_start is None:
            return []
        first = date.fromisoformat(self.run_start)
        return [(first + timedelta(days=i)).isoformat() for i in range(self.run_days)]

    def sampled_dates(self) -> list[str]:
        """The dates episodes are drawn from (training) or held out on, in order; [] without day sampling."""
        return self.run_dates()[: self.sample_days]

    def training_dates(self) -> list[str]:
        return [d for i, d in enumerate(self.sampled_dates()) if (i + 1) % self.held_out_every]

    def held_out_dates(self) -> list[str]:
        return [d for i, d in enumerate(self.sampled_dates()) if not (i + 1) % self.held_out_every]

    def episode_date(self, seed: int) -> str:
        """The training date an episode with `seed` starts on (day sampling), drawn from the seed."""
        dates = self.training_dates()
        return dates[int(np.random.default_rng([int(seed), 0x5B1D]).integers(len(dates)))]

    def date_start_utc(self, iso_date: str) -> float:
        return parse_time(f"{iso_date}T00:00", TIME_ZONE)

    def plan_key(self) -> str:
        """Names the plan and physics a zone network is fitted for."""
        end = f"end{self.end_office_width_m:g}" if self.calibrated else "default"
        return f"sb1-seed{self.plan_seed}-scale{self.plan_scale:g}-{end}-{self.physics}"

    def reset_key(self) -> str:
        """Names the reset field: plan, weather, start and spin-up settings."""
        if not self.calibrated:
            return f"uniform{self.uniform_reset_k:g}"
        weather = self.weather_key()
        if self.run_start is not None:
            text = (
                f"{self.plan_key()}|{weather}|run {self.run_start}+{self.run_days}|{self.spinup_policy}|"
                f"{self.spinup_days}|{self.spinup_start_k}"
            )
            return f"run-{hashlib.sha256(text.encode()).hexdigest()[:12]}"
        if self.reset == "conditioned":
            text = f"{self.plan_key()}|{weather}|{self.start_local}|{self.spinup_hold_k}|{self.conditioned_days}"
            return f"spinup-{hashlib.sha256(text.encode()).hexdigest()[:12]}"
        text = (
            f"{self.plan_key()}|{weather}|{self.start_local}|operational|{self.spinup_policy}|{self.spinup_days}|"
            f"{self.spinup_start_k}"
        )
        return f"operational-{hashlib.sha256(text.encode()).hexdigest()[:12]}"

    def network_name(self) -> str:
        """File stem of the scenario's zone network: plan and physics, scenario, (operational) reset kind and
        modes a zone, or `-projected` for the projected model."""
        stem = f"{self.plan_key()}-{self.zone_network or self.name}"
        stem = stem if not self.calibrated or self.reset == "conditioned" else f"{stem}-{self.reset}"
        return stem + self._modes_suffix()

    def reset_states_name(self) -> str:
        """File stem of the reset field as the zone network's states (`reset/<stem>.npz`): the reset key, and
        the modes a zone (a network with modes has its own states of the same field) or `-projected`."""
        return self.reset_key() + self._modes_suffix()

    def _modes_suffix(self) -> str:
        if self.zone_model == "projected":
            return "-projected"
        return f"-modes{self.zone_modes}" if self.zone_modes else ""
