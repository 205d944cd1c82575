"""SB1's device, material and reward constants (sbsim's `sim_config.gin`, spec Appendix A). SI units."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

AIR_HEAT_CAPACITY = 1006.0  # J/kg/K
WATER_HEAT_CAPACITY = 4180.0  # J/kg/K
WATER_DENSITY = 1000.0  # kg/m3
GRAVITY = 9.8  # m/s2


@dataclass(frozen=True)
class Material:
    """Conductivity k (W/m/K), density rho (kg/m3), heat capacity c_p (J/kg/K)."""

    conductivity: float
    density: float
    heat_capacity: float


@dataclass(frozen=True)
class BuildingConfig:
    """Geometry and materials of the thermal grid."""

    cell_size_m: float = 0.1
    floor_height_m: float = 3.0
    time_step_s: float = 300.0
    convection_coefficient: float = 100.0  # W/m2/K, outside faces
    exterior_wall: Material = Material(0.05, 1.0, 700.0)
    interior_wall: Material = Material(50.0, 1.0, 700.0)  # as intended; Physics decides on the gin swap
    air: Material = Material(50.0, 1.0, 700.0)
    diffuser_spacing: int = 10  # CVs
    diffuser_buffer: int = 3  # CVs


@dataclass(frozen=True)
class HvacConfig:
    """VAVs, air handler and boiler of SB1 (spec §3)."""

    vav_max_air_flow: float = 0.035  # kg/s (sbsim also uses it as m3/s in fan power)
    vav_max_water_flow: float = 0.03  # kg/s
    ahu_recirculation: float = 0.3  # recirculated fraction
    ahu_cooling_setpoint_k: float = 298.0
    ahu_fan_pressure_pa: float = 10_000.0
    ahu_fan_efficiency: float = 0.9
    ahu_max_air_flow: float = 8.67
    boiler_reset_setpoint_k: float = 360.0
    boiler_pump_head_m: float = 6.0
    boiler_pump_efficiency: float = 0.98
    boiler_heating_rate_k_per_min: float = 0.5
    boiler_cooling_rate_k_per_min: float = 0.1
    tank_convection_coefficient: float = 5.6  # W/m2/K
    tank_length_m: float = 2.0
    tank_radius_m: float = 0.5
    tank_water_capacity_m3: float = 1.5
    tank_insulation_conductivity: float = 0.067  # W/m/K
    tank_insulation_thickness_m: float = 0.06


@dataclass(frozen=True)
class ScheduleConfig:
    """Thermostat setpoint schedule (spec §3.5): comfort window on local work-day hours, eco otherwise."""

    comfort_start_hour: int = 6
    comfort_end_hour: int = 19
    comfort_window_k: tuple[float, float] = (294.0, 297.0)
    eco_window_k: tuple[float, float] = (289.0, 298.0)
    time_zone: str = "US/Pacific"


@dataclass(frozen=True)
class OccupancyConfig:
    """sbsim's RandomizedArrivalDepartureOccupancy (spec §5)."""

    occupants_per_zone: int = 1
    earliest_arrival_hour: int = 7
    latest_arrival_hour: int = 12
    earliest_departure_hour: int = 13
    latest_departure_hour: int = 18
    seed: int = 17321
    time_zone: str = "US/Pacific"


@dataclass(frozen=True)
class RewardConfig:
    """3C regret reward (spec §7). Weights need not sum to 1; the reward divides by their sum.

    unoccupied_weights: time-adaptive, occupancy-dependent weights (productivity, energy cost, carbon)
    for the steps at which nobody is in the building; None uses the same weights at every step.
    """

    max_productivity_per_hour: float = 300.0  # $/person/h
    min_productivity_per_hour: float = 100.0
    productivity_midpoint_delta_k: float = 0.5
    productivity_decay_stiffness: float = 4.3  # 1/K
    max_electricity_rate_w: float = 160_000.0
    max_natural_gas_rate_w: float = 400_000.0
    productivity_weight: float = 0.2
    energy_cost_weight: float = 0.4
    carbon_emission_weight: float = 0.4
    unoccupied_weights: tuple[float, float, float] | None = None

    def __post_init__(self) -> None:
        weights = (self.productivity_weight, self.energy_cost_weight, self.carbon_emission_weight)
        for name, w in (("reward weights", weights), ("unoccupied reward weights", self.unoccupied_weights)):
            if w is not None and (len(w) != 3 or not all(np.isfinite(w)) or min(w) < 0 or sum(w) <= 0):
                raise ValueError(f"{name} must be three finite numbers >= 0 with a positive sum, got {w}")
