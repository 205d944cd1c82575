"""SB1's HVAC devices as pure functions over batched arrays (spec §3). K, W, kg/s.

Shapes: per-building quantities are (B,), per-zone quantities (B, Z).
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from sbdata.sim.config import AIR_HEAT_CAPACITY, GRAVITY, WATER_DENSITY, WATER_HEAT_CAPACITY, HvacConfig

OFF, HEAT, COOL, PASSIVE_COOL = 0, 1, 2, 3
MODE_NAMES = ("OFF", "HEAT", "COOL", "PASSIVE_COOL")


def thermostat_update(
    mode: np.ndarray,
    zone_temp: np.ndarray,
    heating_sp: np.ndarray,
    cooling_sp: np.ndarray,
    comfort_now: np.ndarray,
    comfort_before: np.ndarray,
) -> np.ndarray:
    """New thermostat modes (B, Z) (spec §3.4).

    comfort_now: (B,) schedule in comfort mode now; comfort_before: (B,) it was at the previous
    update (False before the first). heating_sp / cooling_sp: (B,) the current window (K).
    """
    lo, hi = heating_sp[:, None], cooling_sp[:, None]
    mid = 0.5 * (hi - lo) + lo
    # Default control with hysteresis to the midpoint: below lo heat; above hi cool; a heating zone keeps
    # heating up to the midpoint and a cooling one cooling down to it. (lo < mid < hi, so the masks
    # below are the nested conditions of spec §3.4 written as boolean algebra.)
    heat = (zone_temp < lo) | ((zone_temp < mid) & (mode == HEAT))
    cool = ~heat & ((zone_temp > hi) | ((zone_temp > mid) & (mode == COOL)))
    default = heat.astype(np.int8) * np.int8(HEAT) + cool.astype(np.int8) * np.int8(COOL)
    stay_passive = (mode == PASSIVE_COOL) & (zone_temp > lo)
    eco = np.where(stay_passive, np.int8(PASSIVE_COOL), default)
    just_left_comfort = ~comfort_now & comfort_before
    out = np.where(comfort_now[:, None], default, np.where(just_left_comfort[:, None], np.int8(PASSIVE_COOL), eco))
    return out.astype(np.int8)


def vav_settings(mode: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Damper and reheat-valve fractions for each thermostat mode (spec §3.1)."""
    active = (mode == HEAT) | (mode == COOL)
    damper = np.where(active, 1.0, 0.1)
    valve = np.where(mode == HEAT, 1.0, 0.0)
    return damper, valve


def vav_discharge(
    damper: np.ndarray,
    valve: np.ndarray,
    supply_air_k: np.ndarray,
    water_k: np.ndarray,
    cfg: HvacConfig,
    above_water: bool = True,
) -> np.ndarray:
    """VAV discharge air temperature T_d (K), sbsim's model: water cooled all the way to T_sa.

    With `above_water=False` the reheat coil cannot heat the air above the water temperature.
    """
    m_air = damper * cfg.vav_max_air_flow
    m_water = valve * cfg.vav_max_water_flow
    t_sa, t_w = supply_air_k[:, None], water_k[:, None]
    difference = AIR_HEAT_CAPACITY * m_air - WATER_HEAT_CAPACITY * m_water
    t_d = (t_sa * difference + t_w * WATER_HEAT_CAPACITY * m_water) / m_air / AIR_HEAT_CAPACITY
    if not above_water:
        t_d = np.where(m_water > 0, np.minimum(t_d, np.maximum(t_w, t_sa)), t_d)
    return t_d


def vav_heat(damper: np.ndarray, discharge_k: np.ndarray, zone_temp: np.ndarray, cfg: HvacConfig) -> np.ndarray:
    """Heat the VAV delivers to its zone (W, + heats): m_air c_air (T_d - T_zone)."""
    return damper * cfg.vav_max_air_flow * AIR_HEAT_CAPACITY * (discharge_k - zone_temp)


def ahu_supply_air(
    recirculation_k: np.ndarray, outside_k: np.ndarray, heating_sp: np.ndarray, cfg: HvacConfig
) -> tuple[np.ndarray, np.ndarray]:
    """(mixed, supply) air temperatures (K) of the air handler (spec §3.2).

    The mixed air follows sbsim's float detail: 0.3 * float32(T_rec) stays float32 under numpy 2.
    """
    r = cfg.ahu_recirculation
    mixed = (np.float32(r) * recirculation_k.astype(np.float32)).astype(np.float64) + (1.0 - r) * outside_k
    cool = cfg.ahu_cooling_setpoint_k
    supply = np.where(mixed > cool, cool, np.where(mixed < heating_sp, heating_sp, mixed))
    return mixed, supply


def ahu_flow(damper: np.ndarray, cfg: HvacConfig) -> np.ndarray:
    """Air handler flow (kg/s): the VAVs' summed demand, capped at the AHU's maximum."""
    return np.minimum((damper * cfg.vav_max_air_flow).sum(axis=1), cfg.ahu_max_air_flow)


def blower_power(flow: np.ndarray, cfg: HvacConfig) -> np.ndarray:
    """Intake plus exhaust fan power (W): Q dp / eta for Q = flow and (1 - r) flow."""
    intake = flow * cfg.ahu_fan_pressure_pa / cfg.ahu_fan_efficiency
    exhaust = (1.0 - cfg.ahu_recirculation) * flow * cfg.ahu_fan_pressure_pa / cfg.ahu_fan_efficiency
    return intake + exhaust


def ahu_thermal_power(flow: np.ndarray, supply_k: np.ndarray, mixed_k: np.ndarray) -> np.ndarray:
    """Signed conditioning rate of the air handler (W, + heating): flow c_air (T_sa - T_mix)."""
    return flow * AIR_HEAT_CAPACITY * (supply_k - mixed_k)


def pump_power(water_flow: np.ndarray, cfg: HvacConfig) -> np.ndarray:
    """Hot-water pump power (W) for a total water flow (kg/s treated as m3/s, as sbsim does)."""
    return water_flow * WATER_DENSITY * GRAVITY * cfg.boiler_pump_head_m / cfg.boiler_pump_efficiency


def boiler_return_temp(valve: np.ndarray, discharge_k: np.ndarray) -> np.ndarray:
    """sbsim's return-water temperature: valve-weighted mean VAV discharge *air* temperature (0 if none)."""
    return (valve * discharge_k).sum(axis=1) / (valve.sum(axis=1) + 1e-6)


def boiler_return_temp_water_side(
    valve: np.ndarray, supply_air_k: np.ndarray, water_k: np.ndarray, reheat_w: np.ndarray, cfg: HvacConfig
) -> np.ndarray:
    """Physically consistent return water (K): supply water less the heat the coils gave the air."""
    m_water = (valve * cfg.vav_max_water_flow).sum(axis=1)
    ret = water_k - reheat_w.sum(axis=1) / (WATER_HEAT_CAPACITY * np.maximum(m_water, 1e-12))
    return np.where(m_water > 0, np.maximum(ret, supply_air_k), 0.0)


@lru_cache(maxsize=16)
def tank_loss_coefficient(cfg: HvacConfig) -> float:
    """Heat loss of the insulated cylindrical tank per kelvin above outside (W/K); 6.2508 for SB1."""
    r1 = cfg.tank_radius_m
    r2 = r1 + cfg.tank_insulation_thickness_m
    conduction = np.log(r2 / r1) / cfg.tank_insulation_conductivity
    convection = 1.0 / cfg.tank_convection_coefficient / r2
    return float(cfg.tank_length_m * 2.0 * np.pi / (conduction + convection))


def ramp_water_sensor(
    current_k: np.ndarray, setpoint_k: np.ndarray, elapsed_s: np.ndarray, cfg: HvacConfig
) -> np.ndarray:
    """Boiler supply-water sensor after `elapsed_s`: ramps toward the setpoint at sbsim's rates."""
    up = np.minimum(current_k + cfg.boiler_heating_rate_k_per_min * elapsed_s / 60.0, setpoint_k)
    down = np.maximum(current_k - cfg.boiler_cooling_rate_k_per_min * elapsed_s / 60.0, setpoint_k)
    return np.where(setpoint_k > current_k, up, np.where(setpoint_k < current_k, down, setpoint_k))
