"""The sized plant (`Physics.plant == "sized"`): the realistic profile's VAVs, air handler, boiler and fans.

sbsim's SB1 gives every VAV the same 0.035 kg/s, counts the air handler's heating and cooling as electricity at
COP 1, charges each heating VAV 1,800 W of pump whatever it draws (kg/s of water used as m3/s) and heats the
boiler's water for free (return water read from the discharge air). Here instead:

- each zone's VAV box has its own design air flow and reheat-coil water flow (`sbdata.sim.sizing`) and modulates
  them, as a VAV box's controller does (ASHRAE Guideline 36's dual-maximum reheat sequence, with a proportional
  loop): when its thermostat heats or cools, it asks for the heat that brings its zone's air to the middle of the
  comfort window within the step (its air's heat capacity over the step times the distance). Heating, it opens
  its reheat valve at the minimum air flow up to the design discharge air temperature, then raises the air flow
  up to the design flow; cooling, it raises the air flow between the minimum and the design flow. Neither
  heating nor cooling, it is at `min_flow_fraction` in the comfort window (the occupied hours' ventilation) and
  shut outside it (the fan runs at night only for the zones that call, as a night cycle does);
- a water coil gives the air eps * min(C_air, C_water) * (T_water - T_air) (effectiveness `coil_effectiveness`),
  and the water returns colder by what it gave;
- the air handler mixes return air with at least `1 - recirculation` outdoor air, and with more when that
  cools the air towards the action's supply-air setpoint for free (a dry-bulb economizer, `economizer`); it
  holds the supply air at the setpoint, heating from the boiler's loop or cooling with electricity at
  `cooling_cop`;
- the boiler burns gas for the heat it gives the water, its tank's loss and warming, and the air handler's
  heating, over `boiler_efficiency`; or, with `heat_source="heat_pump"`, an air-source heat pump gives that heat
  (its water at the setpoint at once: no tank; its casing's loss) for electricity at upstream sbsim's COP,
  clamp(COP_7C + 0.05 (T_out - 7 C), 1, 5), up to `heat_pump_capacity_w`, and an electric backup heater (COP 1)
  gives what exceeds it (upstream's heat pump delivers that part for nothing); the pump draws V rho g H / eta
  for the water's volume flow; the supply fan draws its design power times the part-load curve of the flow's
  share of the design flow.

`sized_setup` and `sized_plant` take the place of `step_kernels.hvac_setup` and `step_kernels.plant` and return
the same arrays; `step_kernels.costs_and_comfort` prices them. Imports the simulator core and `hvac`.
"""

from __future__ import annotations

import numpy as np
from numba import prange

from sbdata.sim.config import AIR_HEAT_CAPACITY, GRAVITY, WATER_HEAT_CAPACITY, HvacConfig, PlantConfig
from sbdata.sim.hvac import devices
from sbdata.sim.hvac.step_kernels import (
    ACCOUNTING_ROWS,
    BLOWER_POWER_W,
    BOILER_GAS_W,
    ELECTRICITY_RATE_W,
    PUMP_POWER_W,
    Q_AHU_W,
    SUPPLY_WATER_K,
    T_MIX_REWARD,
    T_SUPPLY_AIR_REWARD,
    TANK_CHANGE_K,
    WATER_SENSOR_K,
)
from sbdata.sim.jit import batch_kernel, inline_kernel, pairwise_sum

AIR_DENSITY = 1.2  # kg/m3, the supply air whose volume the fan moves

# Index of each constant in the array `plant_constants` returns.
(
    RECIRCULATION,
    MIN_FLOW_FRACTION,
    COIL_EFFECTIVENESS,
    BOILER_EFFICIENCY,
    COOLING_COP,
    FAN_DESIGN_W,
    FAN_C0,
    FAN_C1,
    FAN_C2,
    FAN_C3,
    DESIGN_FLOW,
    PUMP_W_PER_KG_S,
    DT_S,
    HEATING_RATE_K_PER_MIN,
    COOLING_RATE_K_PER_MIN,
    TANK_LOSS_W_PER_K,
    TANK_MASS_KG,
    ECONOMIZER,
    DESIGN_DISCHARGE_K,
    VAV_GAIN,
    HEAT_PUMP,
    HEAT_PUMP_COP,
    HEAT_PUMP_CAPACITY_W,
    VAV_INTEGRAL_STEPS,
    VAV_BAND_MARGIN_K,
) = range(25)

# Upstream sbsim's air-source heat pump (google/sbsim smart_control/simulator/air_source_heat_pump.py).
HEAT_PUMP_RATED_K = 280.15  # its nominal COP is rated at 7 C outdoors
HEAT_PUMP_COP_PER_K = 0.05  # and moves by 0.05 per kelvin of outdoor air
HEAT_PUMP_COP_LIMITS = (1.0, 5.0)
HEAT_PUMP_LOSS_W_PER_K = 5.6 * 4.0  # its casing: 4 m2 at 5.6 W/m2/K above the outdoor air


def plant_constants(plant: PlantConfig, hvac: HvacConfig, design_flow_kg_s: float, dt_s: float) -> np.ndarray:
    """The constants `sized_setup` and `sized_plant` take, for a building whose VAVs add up to `design_flow_kg_s`."""
    fan_design_w = design_flow_kg_s / AIR_DENSITY * plant.fan_pressure_pa / plant.fan_efficiency
    return np.array(
        [
            plant.recirculation,
            plant.min_flow_fraction,
            plant.coil_effectiveness,
            plant.boiler_efficiency,
            plant.cooling_cop,
            fan_design_w,
            *plant.fan_curve,
            design_flow_kg_s,
            GRAVITY * plant.pump_head_m / plant.pump_efficiency,  # W per kg/s of water (its volume x rho g H / eta)
            dt_s,
            hvac.boiler_heating_rate_k_per_min,
            hvac.boiler_cooling_rate_k_per_min,
            devices.tank_loss_coefficient(hvac),
            hvac.tank_water_capacity_m3 * 1000.0,
            float(plant.economizer),
            plant.design_discharge_k,
            plant.vav_gain,
            float(plant.heat_source == "heat_pump"),
            plant.heat_pump_cop,
            plant.heat_pump_capacity_w,
            plant.vav_integral_steps,
            plant.vav_band_margin_k,
        ]
    )


@inline_kernel
def coil_heat(air_flow: float, water_flow: float, air_in_k: float, water_k: float, effectiveness: float) -> float:
    """Heat a water coil gives the air (W, >= 0): eps * min(m_a c_a, m_w c_w) * (T_water - T_air in)."""
    capacity = min(air_flow * AIR_HEAT_CAPACITY, water_flow * WATER_HEAT_CAPACITY)
    return effectiveness * capacity * max(water_k - air_in_k, 0.0)


@inline_kernel
def mixed_air(return_k: float, outside_k: float, supply_k: float, p: np.ndarray) -> float:
    """The air handler's mixed air (K): the minimum outdoor air, or with the economizer as much more as brings the
    mix down to the supply setpoint while the outdoor air is the colder."""
    outdoor = 1.0 - p[RECIRCULATION]
    if p[ECONOMIZER] != 0.0 and outside_k < return_k and supply_k < return_k:
        outdoor = min(max((return_k - supply_k) / (return_k - outside_k), outdoor), 1.0)
    return (1.0 - outdoor) * return_k + outdoor * outside_k


@inline_kernel
def fan_power(flow: float, p: np.ndarray) -> float:
    """Supply-fan power (W): its design power times the part-load curve of the flow's share of the design flow."""
    f = min(max(flow / p[DESIGN_FLOW], 0.0), 1.0)
    return p[FAN_DESIGN_W] * max(p[FAN_C0] + f * (p[FAN_C1] + f * (p[FAN_C2] + f * p[FAN_C3])), 0.0)


@inline_kernel
def discharge_limit(flow: float, design_water: float, supply_k: float, water_k: float, p: np.ndarray) -> float:
    """The warmest discharge air (K) a box gives at `flow` kg/s with its valve open: its coil's, at most the
    design discharge air temperature."""
    q = coil_heat(flow, design_water, supply_k, water_k, p[COIL_EFFECTIVENESS])
    return min(supply_k + q / (flow * AIR_HEAT_CAPACITY), max(p[DESIGN_DISCHARGE_K], supply_k))


@inline_kernel
def vav_box(
    mode: int, integral: float, idle: float, zone_k: float, heating_sp: float, cooling_sp: float,
    capacity: float, design_air: float, design_water: float, supply_k: float, water_k: float, p: np.ndarray,
) -> tuple:  # fmt: skip
    """One VAV box: (damper, valve, discharge K, heat into the zone W, coil heat W, new integral K·steps).

    Its thermostat heating or cooling, its PI loop aims at the window's middle; in the window's deadband (`idle` >
    0: the comfort hours) its cooling loop aims at `vav_band_margin_k` below the cooling edge once the zone is above
    that, its heating loop as far above the heating edge (a box's zone setpoints sit inside the thermostat's). The
    loop asks for `vav_gain` x the air's heat capacity (J/K) over the step times (e + integral /
    `vav_integral_steps`), e = target - zone; the integral sums e while the box is not at a limit (no wind-up), never
    asks for the other loop's side (a cooling loop's integral stays <= 0, a heating loop's >= 0) and is 0 when no
    loop acts. Otherwise the box gives `idle` of its design flow at the supply air."""
    m_min = max(p[MIN_FLOW_FRACTION], 1e-3) * design_air
    target = 0.5 * (heating_sp + cooling_sp)
    calling = (mode == devices.HEAT) | (mode == devices.COOL)
    heating, cooling = mode == devices.HEAT, mode == devices.COOL
    if not calling and idle > 0.0:
        if zone_k > cooling_sp - p[VAV_BAND_MARGIN_K]:
            cooling, target = True, cooling_sp - p[VAV_BAND_MARGIN_K]
        elif zone_k < heating_sp + p[VAV_BAND_MARGIN_K]:
            heating, target = True, heating_sp + p[VAV_BAND_MARGIN_K]
    error = target - zone_k
    kept = max(integral, 0.0) if heating else (min(integral, 0.0) if cooling else 0.0)  # the loop's own side
    summed = kept + error
    summed = max(summed, 0.0) if heating else (min(summed, 0.0) if cooling else 0.0)
    need = p[VAV_GAIN] * capacity / p[DT_S] * (error + summed / p[VAV_INTEGRAL_STEPS])
    if heating and need > 0.0:
        low = m_min * AIR_HEAT_CAPACITY * (discharge_limit(m_min, design_water, supply_k, water_k, p) - zone_k)
        m = m_min
        if need > low:  # the minimum flow at its warmest discharge is not enough: more air (dual maximum)
            high = (
                design_air
                * AIR_HEAT_CAPACITY
                * (discharge_limit(design_air, design_water, supply_k, water_k, p) - zone_k)
            )
            if high > low:
                m = m_min + min((need - low) / (high - low), 1.0) * (design_air - m_min)
        t_d = discharge_limit(m, design_water, supply_k, water_k, p)
        t_d = max(min(t_d, zone_k + need / (m * AIR_HEAT_CAPACITY)), supply_k)
        q_coil = m * AIR_HEAT_CAPACITY * (t_d - supply_k)
        span = p[COIL_EFFECTIVENESS] * max(water_k - supply_k, 1e-9) * design_water * WATER_HEAT_CAPACITY
        valve = min(q_coil / span, 1.0) if span > 0.0 else 0.0
        q = m * AIR_HEAT_CAPACITY * (t_d - zone_k)
        if q < need - 1e-6 * need:  # at a limit: hold the integral
            summed = kept
        return m / design_air, valve, t_d, q, q_coil, summed
    d = idle
    if calling or cooling:  # at least the minimum flow
        d = m_min / design_air
        if cooling and need < 0.0 and supply_k < zone_k:
            d = min(max(need / (AIR_HEAT_CAPACITY * (supply_k - zone_k)), m_min), design_air) / design_air
    m = d * design_air
    q = m * AIR_HEAT_CAPACITY * (supply_k - zone_k)
    if abs(q - need) > 1e-6 * abs(need) + 1e-9:  # at a limit (or no loop): hold the integral
        summed = kept
    return d, 0.0, supply_k, q, 0.0, summed


@inline_kernel
def heat_pump_cop(outside_k: float, nominal_cop: float) -> float:
    """The heat pump's COP at outdoor air `outside_k` (upstream sbsim's linear curve, clamped to [1, 5])."""
    cop = nominal_cop + HEAT_PUMP_COP_PER_K * (outside_k - HEAT_PUMP_RATED_K)
    return min(max(cop, HEAT_PUMP_COP_LIMITS[0]), HEAT_PUMP_COP_LIMITS[1])


@inline_kernel
def heat_pump_power(heat_w: float, outside_k: float, nominal_cop: float, capacity_w: float) -> float:
    """Electricity (W) for `heat_w` of heat: up to `capacity_w` from the heat pump at its COP, the rest from the
    electric backup heater at COP 1."""
    delivered = min(max(heat_w, 0.0), capacity_w)
    return delivered / heat_pump_cop(outside_k, nominal_cop) + max(heat_w - capacity_w, 0.0)


@batch_kernel
def sized_setup(
    mode, zone_temp, heating_sp, cooling_sp, comfort_now, comfort_before, t_rec, t_inf, water_k, air_k, zone_air,
    zone_water, zone_capacity, integral, p,
):  # fmt: skip
    """Thermostats, VAVs and air handler at t_k from the pre-solve zone means (B, Z) (K), with each zone's design
    air and water flows `zone_air`, `zone_water` (Z,) kg/s, its air's heat capacity `zone_capacity` (Z,) J/K and
    the boxes' PI integrals `integral` (B, Z) K·steps, which it updates in place.
    Returns what `step_kernels.hvac_setup` does: (mode, damper, valve, discharge K, zone heat W) of shape (B, Z)
    and (mixed air K, supply air K, air flow kg/s, water flow kg/s, return water K, heating requests) of shape
    (B,)."""
    nb, nz = zone_temp.shape
    new_mode = np.empty((nb, nz), np.int8)
    damper = np.empty((nb, nz))
    valve = np.empty((nb, nz))
    discharge = np.empty((nb, nz))
    heat = np.empty((nb, nz))
    t_mix = np.empty(nb)
    t_sa = np.empty(nb)
    flow = np.empty(nb)
    water_flow = np.empty(nb)
    return_k = np.empty(nb)
    requests = np.empty(nb)
    for b in prange(nb):
        air_terms = np.empty(nz)
        water_terms = np.empty(nz)
        coil_terms = np.empty(nz)
        heating = 0
        t_mix[b] = mixed_air(t_rec[b], t_inf[b], air_k[b], p)
        t_sa[b] = air_k[b]
        for z in range(nz):
            t = zone_temp[b, z]
            m = devices.thermostat_mode(mode[b, z], t, heating_sp[b], cooling_sp[b], comfort_now[b], comfort_before[b])
            idle = p[MIN_FLOW_FRACTION] if comfort_now[b] else 0.0  # out of the comfort window: off unless called
            d, v, t_d, q, q_coil, integral[b, z] = vav_box(
                m, integral[b, z], idle, t, heating_sp[b], cooling_sp[b], zone_capacity[z], zone_air[z],
                zone_water[z], t_sa[b], water_k[b], p,
            )  # fmt: skip
            new_mode[b, z], damper[b, z], valve[b, z], discharge[b, z], heat[b, z] = m, d, v, t_d, q
            air_terms[z], water_terms[z], coil_terms[z] = d * zone_air[z], v * zone_water[z], q_coil
            heating += v > 0.0
        flow[b] = pairwise_sum(air_terms, 0, nz)
        water_flow[b] = pairwise_sum(water_terms, 0, nz)
        requests[b] = heating  # the boxes whose valve is open
        reheat = pairwise_sum(coil_terms, 0, nz)
        return_k[b] = water_k[b] - reheat / (water_flow[b] * WATER_HEAT_CAPACITY) if water_flow[b] > 0 else water_k[b]
    return new_mode, damper, valve, discharge, heat, t_mix, t_sa, flow, water_flow, return_k, requests


@batch_kernel
def sized_plant(t_rec, t_inf, air_k, water_k, flow, water_flow, return_k, water_sensor, p):
    """The sized plant at t_{k+1} (`step_kernels.plant`'s rows): the boiler sensor, the air handler's coils, the
    supply fan, the pump and the boiler, from the setup's flows and return water."""
    nb = t_rec.shape[0]
    out = np.empty((len(ACCOUNTING_ROWS), nb))
    dt = p[DT_S]
    heat_pump = p[HEAT_PUMP] != 0.0
    for b in prange(nb):
        if heat_pump:  # no tank: the water leaves at the setpoint
            sensor = water_k[b]
        else:
            sensor = devices.ramp_water_sensor(
                water_sensor[b], water_k[b], dt, p[HEATING_RATE_K_PER_MIN], p[COOLING_RATE_K_PER_MIN]
            )
        tank_change = sensor - water_sensor[b]
        t_mix = mixed_air(t_rec[b], t_inf[b], air_k[b], p)
        q_ahu = flow[b] * AIR_HEAT_CAPACITY * (air_k[b] - t_mix)  # + heating coil, - cooling coil
        supply = devices.boiler_supply_water(water_k[b], return_k[b])
        fan = fan_power(flow[b], p)
        pump = water_flow[b] * p[PUMP_W_PER_KG_S]
        cooling = max(-q_ahu, 0.0) / p[COOLING_COP]
        if heat_pump:
            to_water = devices.boiler_gas(
                supply, return_k[b], water_flow[b], t_inf[b], 0.0, 0.0, 0.0, dt
            ) + HEAT_PUMP_LOSS_W_PER_K * max(supply - t_inf[b], 0.0)
            heating = heat_pump_power(to_water + max(q_ahu, 0.0), t_inf[b], p[HEAT_PUMP_COP], p[HEAT_PUMP_CAPACITY_W])
            gas = 0.0
        else:
            to_water = devices.boiler_gas(
                supply, return_k[b], water_flow[b], t_inf[b], tank_change, p[TANK_LOSS_W_PER_K], p[TANK_MASS_KG], dt
            )
            heating = 0.0
            gas = (to_water + max(q_ahu, 0.0)) / p[BOILER_EFFICIENCY]
        out[WATER_SENSOR_K, b] = sensor
        out[TANK_CHANGE_K, b] = tank_change
        out[T_MIX_REWARD, b] = t_mix
        out[T_SUPPLY_AIR_REWARD, b] = air_k[b]
        out[BLOWER_POWER_W, b] = fan
        out[Q_AHU_W, b] = q_ahu
        out[PUMP_POWER_W, b] = pump
        out[BOILER_GAS_W, b] = gas
        out[ELECTRICITY_RATE_W, b] = fan + pump + cooling + heating
        out[SUPPLY_WATER_K, b] = supply
    return out
