"""`EnvConfig`: everything that defines an environment, as a frozen dataclass over a named scenario."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from sbdata.floor_store import load_floors
from sbdata.observations import OBSERVATION_SETS
from sbdata.scenarios import Scenario, ScenarioError, get_scenario
from sbdata.sim.physics import Physics
from sbdata.sim.simulator import AIR_SETPOINT_LIMITS_K, WATER_SETPOINT_LIMITS_K

ENV_DISCOUNT = 0.9  # sbsim's per-step environment discount


@dataclass(frozen=True)
class EnvConfig:
    """Everything that defines an environment. None keeps the scenario's value.

    water_bounds_k / air_bounds_k: native range (K) that actions -1..1 map onto. reward_weights:
    (productivity, energy cost, carbon). reward_weights_unoccupied: time-adaptive weights for the
    steps with nobody in the building (None: reward_weights at every step). reward_max_electricity_w: the
    electricity rate (W) at which the reward's cost and carbon terms are capped and reach 1.
    observation: "sbsim" (53) or "fourier" (61). weather_csv: an sbsim-format replay file (Time as
    YYYYMMDD-HHMM UTC, TempF) in place of the scenario's weather; a calibrated scenario spins its reset
    field up on the grid under that weather at the first reset (minutes at full size, then cached).
    water_below_outside: "raise" (sbsim's assert, `WaterBelowOutsideError`) or "clip" (raise the
    setpoint to the outdoor temperature, flagged in info["water_clipped"]). zone_modes: at zone fidelity,
    the network whose state carries that many modes a zone (`Scenario.zone_modes`; docs/validation.md).
    zone_model: at zone fidelity, "network" (the fitted network) or "projected" (the grid's own system
    projected onto nodes and modes, realistic day-sampling scenarios: `Scenario.zone_model`).
    """

    scenario: str = "sb1-summer"
    fidelity: str = "zone"
    physics: str | None = None
    days: int | None = None
    start: str | None = None
    calibrated: bool | None = None
    reset: str | None = None
    plan_scale: float | None = None
    water_bounds_k: tuple[float, float] | None = None
    air_bounds_k: tuple[float, float] | None = None
    observation: str = "sbsim"
    reward_weights: tuple[float, float, float] | None = None
    reward_weights_unoccupied: tuple[float, float, float] | None = None
    reward_max_electricity_w: float | None = None
    weather_csv: str | None = None
    zone_modes: int | None = None
    zone_model: str | None = None
    env_discount: float = ENV_DISCOUNT
    water_below_outside: str = "raise"
    occupancy_normalization: float = 125.0

    def resolve(self) -> Scenario:
        """The scenario with this config's overrides, or a `ScenarioError` naming the bad setting."""
        changes = {}
        for key, field_name in (
            ("days", "days"),
            ("start", "start_local"),
            ("calibrated", "calibrated"),
            ("reset", "reset"),
            ("plan_scale", "plan_scale"),
            ("physics", "physics"),
            ("water_bounds_k", "water_bounds_k"),
            ("air_bounds_k", "air_bounds_k"),
            ("reward_max_electricity_w", "reward_max_electricity_w"),
            ("weather_csv", "weather_csv"),
            ("zone_modes", "zone_modes"),
            ("zone_model", "zone_model"),
        ):
            value = getattr(self, key)
            if value is not None:
                changes[field_name] = tuple(float(v) for v in value) if key.endswith("bounds_k") else value
        scale = self.plan_scale
        if scale is not None and (
            isinstance(scale, bool) or not isinstance(scale, int | float) or not (np.isfinite(scale) and scale > 0)
        ):
            raise ScenarioError(f"plan_scale must be a positive finite number, got {scale!r}")
        if self.weather_csv is not None and not Path(self.weather_csv).is_file():
            raise ScenarioError(f"weather_csv {self.weather_csv!r} is not a file")
        sc = get_scenario(self.scenario, **changes)
        cap = sc.reward_max_electricity_w
        if isinstance(cap, bool) or not isinstance(cap, int | float) or not (np.isfinite(cap) and cap > 0):
            raise ScenarioError(f"reward_max_electricity_w must be a positive number of watts, got {cap!r}")
        if isinstance(sc.days, bool) or not isinstance(sc.days, int) or sc.days < 1:
            raise ScenarioError(f"days must be a whole number >= 1, got {sc.days!r}")
        for name, (lo, hi), (min_k, max_k) in (
            ("water_bounds_k", sc.water_bounds_k, WATER_SETPOINT_LIMITS_K),
            ("air_bounds_k", sc.air_bounds_k, AIR_SETPOINT_LIMITS_K),
        ):
            if not (np.isfinite(lo) and np.isfinite(hi) and min_k <= lo < hi <= max_k):
                raise ScenarioError(
                    f"{name} ({lo}, {hi}) is not allowed: it needs {min_k} <= low < high <= {max_k} K, "
                    "what the devices accept"
                )
        if self.fidelity not in ("zone", "grid"):
            raise ScenarioError(f"unknown fidelity {self.fidelity!r}: allowed are 'zone' and 'grid'")
        if self.observation not in OBSERVATION_SETS:
            raise ScenarioError(f"unknown observation set {self.observation!r}: allowed are {sorted(OBSERVATION_SETS)}")
        if self.water_below_outside not in ("raise", "clip"):
            raise ScenarioError(f"water_below_outside must be 'raise' or 'clip', got {self.water_below_outside!r}")
        if not 0.0 < self.env_discount <= 1.0:
            raise ScenarioError(f"env_discount must be in (0, 1], got {self.env_discount}")
        try:
            sc.start_utc  # noqa: B018 - parse now so a bad start fails at construction
            Physics.named(sc.physics)
        except ValueError as exc:
            raise ScenarioError(str(exc)) from exc
        return sc

    def searched_floors(self) -> dict | None:
        """This building's and day's searched floors (`sbdata floor-search`), or None where none was searched."""
        return load_floors(self)


def make_config(**kwargs) -> EnvConfig:
    """An `EnvConfig` from keywords; unknown keywords raise `ScenarioError` naming them."""
    names = {f.name for f in dataclasses.fields(EnvConfig)}
    unknown = sorted(set(kwargs) - names)
    if unknown:
        raise ScenarioError(f"unknown environment keywords {unknown}: allowed are {sorted(names)}")
    for key in ("reward_weights", "reward_weights_unoccupied"):
        if kwargs.get(key) is not None:
            try:
                weights = tuple(float(w) for w in kwargs[key])
            except (TypeError, ValueError) as exc:
                raise ScenarioError(f"{key} must be three numbers, got {kwargs[key]!r}") from exc
            if len(weights) != 3 or not all(np.isfinite(weights)) or min(weights) < 0 or sum(weights) <= 0:
                raise ScenarioError(f"{key} must be three finite numbers >= 0 with a positive sum, got {kwargs[key]!r}")
            kwargs[key] = weights
    return EnvConfig(**kwargs)
