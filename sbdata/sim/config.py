"""SB1's device, material and reward constants (sbsim's `sim_config.gin`, spec Appendix A). SI units."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

AIR_HEAT_CAPACITY = 1006.0  # J/kg/K
WATER_HEAT_CAPACITY = 4180.0  # J/kg/K
WATER_DENSITY = 1000.0  # kg/m3
GRAVITY = 9.8  # m/s2
HEAT_SOURCES = ("boiler", "heat_pump")  # PlantConfig.heat_source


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
    interior_mass: Material = Material(21.0, 76.0, 880.0)  # Physics.interior_mass only: docs/physics.md
    # Physics.interior_radiation only (`sbdata.sim.thermal.radiation`): upstream sbsim's interior-wall emissivity,
    # and the temperature the exchange is linearised about
    interior_wall_emissivity: float = 0.8
    radiation_mean_k: float = 294.0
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
class PlantConfig:
    """The sized plant (`Physics.plant == "sized"`, `sbdata.sim.hvac.sized`): VAV boxes sized zone by zone for
    design days (`sbdata.sim.sizing`), an air handler holding its supply air at the action's setpoint, and the
    devices' efficiencies. K, W, Pa, m; docs/physics.md names the source of each default."""

    recirculation: float = 0.8  # recirculated share of the supply air at minimum outdoor air
    economizer: bool = True  # more outdoor air when it cools the supply air for free
    min_flow_fraction: float = 0.25  # a VAV's damper when it neither heats nor cools
    vav_gain: float = 1.0  # a VAV box's PI loop: heat asked = gain x air capacity / dt x (e + sum of e / steps)
    vav_integral_steps: float = 4.0  # its integral time, in 300 s steps
    vav_band_margin_k: float = 1.0  # in the deadband a box's loops act within this of the window's edges
    coil_effectiveness: float = 0.7  # a water coil's Q = eps * min(C_air, C_water) * (T_water - T_air)
    boiler_efficiency: float = 0.81  # gas in = heat to the water / efficiency
    cooling_cop: float = 3.4  # cooling coil electricity = heat removed / COP
    fan_pressure_pa: float = 1314.7  # supply fan pressure rise at design flow
    fan_efficiency: float = 0.6  # fan and motor at design flow
    fan_curve: tuple[float, float, float, float] = (0.0013, 0.1470, 0.9506, -0.0998)  # part-load power (flow share)
    pump_head_m: float = 18.0
    pump_efficiency: float = 0.7
    heat_source: str = "boiler"  # "heat_pump": an air-source heat pump heats the water (electricity, not gas)
    heat_pump_cop: float = 3.2  # the heat pump's COP at 7 C outdoors (upstream sbsim's Aermec 0700)
    heat_pump_capacity_w: float = 180_000.0  # the most heat it gives the water; an electric backup heater gives more
    design_heating_outside_k: float = 273.15
    design_cooling_outside_k: float = 308.15
    design_supply_air_k: float = 285.95  # the cooling design's supply air (12.8 C)
    design_discharge_k: float = 313.15  # the heating design's VAV discharge air (40 C)
    design_water_drop_k: float = 11.0  # supply less return water at a coil's design flow
    design_water_k: float = 355.0  # the water the coils are sized at
    heating_sizing_factor: float = 1.25
    cooling_sizing_factor: float = 1.15

    def __post_init__(self) -> None:
        if not (isinstance(self.vav_gain, int | float) and 0.0 < self.vav_gain <= 4.0):
            raise ValueError(f"vav_gain must be in (0, 4], got {self.vav_gain!r}")
        if not (isinstance(self.vav_integral_steps, int | float) and self.vav_integral_steps >= 1.0):
            raise ValueError(f"vav_integral_steps must be a number >= 1, got {self.vav_integral_steps!r}")
        if not (isinstance(self.vav_band_margin_k, int | float) and 0.0 <= self.vav_band_margin_k <= 1.5):
            raise ValueError(f"vav_band_margin_k must be in [0, 1.5] K, got {self.vav_band_margin_k!r}")
        for name in ("recirculation", "min_flow_fraction", "coil_effectiveness", "boiler_efficiency"):
            value = getattr(self, name)
            if not (np.isfinite(value) and 0 < value <= 1) and not (name == "recirculation" and value == 0):
                raise ValueError(f"{name} must be in (0, 1], got {value!r}")
        for name in ("cooling_cop", "fan_pressure_pa", "fan_efficiency", "pump_head_m", "pump_efficiency",
                     "design_water_drop_k", "heating_sizing_factor", "cooling_sizing_factor", "heat_pump_cop",
                     "heat_pump_capacity_w"):  # fmt: skip
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be a positive number, got {value!r}")
        if self.heat_source not in HEAT_SOURCES:
            raise ValueError(f"unknown heat_source {self.heat_source!r}: allowed are {', '.join(HEAT_SOURCES)}")
        if not self.design_supply_air_k < self.design_discharge_k < self.design_water_k:
            raise ValueError(
                "the design temperatures need supply air < discharge air < water, got "
                f"{self.design_supply_air_k}, {self.design_discharge_k}, {self.design_water_k} K"
            )


def _fractions(name: str, values: tuple[float, ...]) -> None:
    if len(values) != 24 or not all(np.isfinite(values)) or min(values) < 0 or max(values) > 1:
        raise ValueError(f"{name} must be 24 hourly fractions in [0, 1], got {values!r}")


# The DOE/PNNL prototype medium office (ASHRAE 90.1-2019) schedules BLDG_LIGHT_SCH and BLDG_EQUIP_SCH, hour by
# hour from 00:00, on weekdays and on Sundays and holidays (docs/physics.md).
DOE_LIGHTING_WEEKDAY = (0.05, 0.05, 0.05, 0.05, 0.05, 0.1, 0.0862, 0.2587) + (0.7761,) * 9 + (
    0.4312, 0.2587, 0.2587, 0.1725, 0.1725, 0.0862, 0.0431)  # fmt: skip
DOE_LIGHTING_SUNDAY = (0.05,) * 6 + (0.0431,) * 12 + (0.05,) * 6
DOE_PLUGS_WEEKDAY = (0.3077,) * 6 + (0.3812, 0.3812) + (0.8578,) * 4 + (0.7625,) + (0.8578,) * 4 + (
    0.4765,) + (0.3812,) * 6  # fmt: skip
DOE_PLUGS_SUNDAY = (0.2308,) * 6 + (0.2859,) * 12 + (0.2308,) * 6


@dataclass(frozen=True)
class GainsConfig:
    """Internal heat gains (`Physics.internal_gains`, `sbdata.sim.inputs.gains`): the sensible heat of one person
    (W) at one person per `m2_per_person` of zone floor when every occupant the occupancy model places in the
    zone is in; lighting and plug-load power densities (W/m2 of zone floor) and their hourly schedules
    (fractions, local hours 0-23) on work days and on other days. Defaults: the DOE prototype medium office."""

    m2_per_person: float = 18.58
    sensible_w_per_person: float = 70.0
    lighting_w_per_m2: float = 6.89
    plug_w_per_m2: float = 8.07
    lighting_work_day: tuple[float, ...] = DOE_LIGHTING_WEEKDAY
    lighting_other_day: tuple[float, ...] = DOE_LIGHTING_SUNDAY
    plug_work_day: tuple[float, ...] = DOE_PLUGS_WEEKDAY
    plug_other_day: tuple[float, ...] = DOE_PLUGS_SUNDAY

    def __post_init__(self) -> None:
        for name in ("sensible_w_per_person", "lighting_w_per_m2", "plug_w_per_m2"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value >= 0):
                raise ValueError(f"{name} must be a finite number >= 0, got {value!r}")
        if not (np.isfinite(self.m2_per_person) and self.m2_per_person > 0):
            raise ValueError(f"m2_per_person must be a positive number, got {self.m2_per_person!r}")
        for name in ("lighting_work_day", "lighting_other_day", "plug_work_day", "plug_other_day"):
            _fractions(name, getattr(self, name))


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
