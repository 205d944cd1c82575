"""The grid-fidelity SB1 simulator: a static `Building`, a batched `SimState`, and `step`.

One `step` advances B copies of the building by one 300 s step in sbsim's order (spec §1.2):
thermostats and VAVs from the pre-solve zone means at t_k; the new setpoints; the AHU supply air
from the pre-solve whole-grid mean and T_inf(t_k); the Jacobi solve with the previous step's VAV
heat; the within-room shuffle; the VAV outputs (the next step's heat); then the observation-time
boiler sensor and occupancy query at t_k, and the reward-time accounting at t_{k+1}.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from sbdata.sim import devices, tariffs
from sbdata.sim.clock import iso_utc
from sbdata.sim.config import (
    WATER_HEAT_CAPACITY,
    BuildingConfig,
    HvacConfig,
    OccupancyConfig,
    RewardConfig,
    ScheduleConfig,
)
from sbdata.sim.errors import SetpointError, SimulationError, WaterBelowOutsideError
from sbdata.sim.exogenous import Exogenous, exogenous
from sbdata.sim.floorplan import FloorPlan, preprocess_plan
from sbdata.sim.grid_model import GridModel, build_grid_model
from sbdata.sim.physics import Physics
from sbdata.sim.reward import productivity_regret, regret_reward
from sbdata.sim.weather import Weather
from sbdata.sim.zone_model import ZoneModel, ZoneParams

ThermalModel = GridModel | ZoneModel
# Damper and valve of each thermostat mode, indexed by mode (OFF, HEAT, COOL, PASSIVE_COOL = 0..3).
DAMPER_BY_MODE, VALVE_BY_MODE = devices.vav_settings(
    np.array([devices.OFF, devices.HEAT, devices.COOL, devices.PASSIVE_COOL])
)

# Native setpoints the devices accept (K): liquid water for the boiler, plausible air for the AHU.
WATER_SETPOINT_LIMITS_K = (273.15, 373.15)
AIR_SETPOINT_LIMITS_K = (273.15, 323.15)


@dataclass(frozen=True)
class Building:
    """Everything about a simulated building that does not change while it runs."""

    floorplan: FloorPlan
    thermal: ThermalModel
    weather: Weather
    physics: Physics = field(default_factory=Physics)
    config: BuildingConfig = field(default_factory=BuildingConfig)
    hvac: HvacConfig = field(default_factory=HvacConfig)
    schedule: ScheduleConfig = field(default_factory=ScheduleConfig)
    occupancy: OccupancyConfig = field(default_factory=OccupancyConfig)
    reward: RewardConfig = field(default_factory=RewardConfig)

    @property
    def n_zones(self) -> int:
        return self.floorplan.n_zones

    @property
    def dt(self) -> float:
        return self.config.time_step_s

    @property
    def fidelity(self) -> str:
        return self.thermal.fidelity


def make_building(
    plan: np.ndarray,
    weather: Weather,
    physics: Physics | str = "sbsim",
    config: BuildingConfig | None = None,
    hvac: HvacConfig | None = None,
    schedule: ScheduleConfig | None = None,
    occupancy: OccupancyConfig | None = None,
    reward: RewardConfig | None = None,
    fidelity: str = "grid",
    zone_params: ZoneParams | None = None,
) -> Building:
    """Preprocess `plan` (sbsim's 0/1/2 codes) and build its thermal model.

    fidelity: "grid" (sbsim's control-volume grid) or "zone" (the reduced-order network fitted to
    the grid; needs `zone_params`, see `sbdata.sim.zone_model`).
    """
    physics = Physics.named(physics)
    config = config or BuildingConfig()
    fp = preprocess_plan(
        plan,
        config.cell_size_m,
        config.diffuser_spacing,
        config.diffuser_buffer,
        physics.diffuser_buffer_columns,
    )
    if fidelity == "grid":
        thermal: ThermalModel = build_grid_model(fp, config, physics)
    elif fidelity == "zone":
        if zone_params is None:
            raise ValueError("fidelity 'zone' needs zone_params (fitted with sbdata.sim.zone_fit)")
        thermal = ZoneModel.from_params(zone_params, fp)
    else:
        raise ValueError(f"unknown fidelity {fidelity!r}: allowed are 'grid' and 'zone'")
    return Building(
        floorplan=fp,
        thermal=thermal,
        weather=weather,
        physics=physics,
        config=config,
        hvac=hvac or HvacConfig(),
        schedule=schedule or ScheduleConfig(),
        occupancy=occupancy or OccupancyConfig(),
        reward=reward or RewardConfig(),
    )


@dataclass
class SimState:
    """Batched dynamic state at time t_k (B buildings). Temperatures in K, heat in W."""

    k: np.ndarray  # (B,) steps taken this episode
    temp: np.ndarray  # thermal state: (B, H, W) float32 grid, or (B, nodes) for the zone fidelity
    zone_q: np.ndarray  # (B, Z) VAV heat waiting to enter the next solve
    mode: np.ndarray  # (B, Z) thermostat modes
    comfort_before: np.ndarray  # (B,) schedule state at the previous thermostat update
    zone_temp: np.ndarray  # (B, Z) mean air temperature of each zone (K)
    zone_sensor: np.ndarray  # (B, Z) the VAVs' zone_air_temperature reading (0 K at reset)
    water_setpoint: np.ndarray  # (B,) boiler setpoint in force
    air_setpoint: np.ndarray  # (B,) AHU heating supply-air setpoint in force
    water_sensor: np.ndarray  # (B,) boiler supply-water sensor (ramped)
    tank_change: np.ndarray  # (B,) sensor change at the last read (K)
    exo: Exogenous  # the episode's time, weather, tariffs and occupants
    shuffle_rngs: list[np.random.Generator]

    @property
    def batch(self) -> int:
        return self.k.shape[0]

    @property
    def t(self) -> np.ndarray:
        """(B,) current UTC epoch seconds."""
        return self.exo.t[np.arange(self.batch), self.k]


def reset(
    building: Building,
    start_utc: float | np.ndarray,
    batch: int = 1,
    initial_temp: float | np.ndarray = 294.0,
    seeds: list[int] | None = None,
    n_steps: int = 288,
    occupancy_seeds: list[int] | None = None,
) -> SimState:
    """A fresh state of `batch` episodes of `n_steps` steps at `start_utc` (epoch seconds, scalar or (B,)).

    initial_temp: a uniform K value, a field the thermal model accepts ((H, W) or (B, H, W) for the
    grid, (nodes,) or (B, nodes) for the zone fidelity). seeds: one per building; each seeds its
    within-room shuffle. occupancy_seeds: one per building for the occupants' RandomState; by
    default sbsim's seed (`OccupancyConfig.seed`) in every building, as in sbsim.
    """
    if n_steps < 1:
        raise ValueError(f"n_steps must be >= 1, got {n_steps}")
    seeds = list(range(batch)) if seeds is None else list(seeds)
    if len(seeds) != batch:
        raise ValueError(f"need one seed per building: got {len(seeds)} seeds for batch {batch}")
    occupancy_seeds = [building.occupancy.seed] * batch if occupancy_seeds is None else list(occupancy_seeds)
    temp = building.thermal.initial(initial_temp, batch)
    z = building.n_zones
    hv = building.hvac
    start = np.broadcast_to(np.asarray(start_utc, np.float64), (batch,))
    exo = exogenous(
        start,
        n_steps,
        building.dt,
        building.weather,
        building.schedule,
        building.occupancy,
        z,
        building.physics,
        occupancy_seeds,
    )
    return SimState(
        k=np.zeros(batch, np.int64),
        temp=temp,
        zone_q=np.zeros((batch, z)),
        mode=np.zeros((batch, z), np.int8),
        comfort_before=np.zeros(batch, bool),
        zone_temp=building.thermal.zone_means(temp),
        zone_sensor=np.zeros((batch, z)),
        water_setpoint=np.full(batch, hv.boiler_reset_setpoint_k),
        air_setpoint=np.full(batch, 285.0),
        water_sensor=np.full(batch, hv.boiler_reset_setpoint_k),
        tank_change=np.zeros(batch),
        exo=exo,
        shuffle_rngs=[np.random.default_rng(s) for s in seeds],
    )


def check_setpoints(water_k: np.ndarray, air_k: np.ndarray, batch: int) -> tuple[np.ndarray, np.ndarray]:
    """Native setpoints as (B,) float64, or a `SetpointError` naming the bad value."""
    w, a = np.asarray(water_k, np.float64), np.asarray(air_k, np.float64)
    (wl, wh), (al, ah) = WATER_SETPOINT_LIMITS_K, AIR_SETPOINT_LIMITS_K
    if w.shape == a.shape == (batch,) and wl <= w.min() and w.max() <= wh and al <= a.min() and a.max() <= ah:
        return w, a  # the common case, checked in four reductions (NaN fails them and is named below)
    out = []
    for name, value, (lo, hi) in (
        ("water", water_k, WATER_SETPOINT_LIMITS_K),
        ("air", air_k, AIR_SETPOINT_LIMITS_K),
    ):
        arr = np.asarray(value, np.float64)
        if arr.ndim == 0:
            arr = np.full(batch, float(arr))
        if arr.shape != (batch,):
            raise SetpointError(f"{name} setpoint must be a scalar or shape ({batch},), got shape {arr.shape}")
        bad = ~np.isfinite(arr) | (arr < lo) | (arr > hi)
        if bad.any():
            b = int(np.flatnonzero(bad)[0])
            raise SetpointError(
                f"{name} setpoint {float(arr[b])} K (building {b}) is not allowed: it must be a finite value "
                f"in [{lo}, {hi}] K"
            )
        out.append(arr)
    return out[0], out[1]


def step(building: Building, state: SimState, water_k, air_k, clip_water: bool = False) -> dict[str, np.ndarray]:
    """Advance `state` by one step in place with native setpoints (K); return the step's outputs.

    water_k: boiler supply-water setpoint; air_k: AHU supply-air heating setpoint; each a scalar
    or (B,). Outputs are (B,) or (B, Z) arrays; energies are rates in W over the step, costs in
    USD and carbon in kg CO2 for the step. A supply water below the outdoor temperature raises
    `WaterBelowOutsideError` as sbsim's assert does, unless `clip_water`, which raises the
    setpoint to the warmer of the step's two outdoor temperatures and flags it in `water_clipped`.
    """
    ph, hv, dt, th = building.physics, building.hvac, building.dt, building.thermal
    batch = state.batch
    water_k, air_k = check_setpoints(water_k, air_k, batch)
    k = state.k
    exo = state.exo
    if (k >= exo.n_steps).any():
        b = int(np.flatnonzero(k >= exo.n_steps)[0])
        raise SimulationError(f"building {b} has finished its {exo.n_steps}-step episode: reset it before stepping")
    # Index of each episode's current step: a plain column when every episode is at the same step.
    if k.min() == k.max():
        k0 = int(k[0])
        now, nxt = (slice(None), k0), (slice(None), k0 + 1)
    else:
        rows = np.arange(batch)
        now, nxt = (rows, k), (rows, k + 1)
    t0, t1 = exo.t[now], exo.t[nxt]
    t_inf0, t_inf1 = exo.outside_k[now], exo.outside_k[nxt]
    clipped = np.zeros(batch, bool)
    if clip_water:
        floor = np.maximum(t_inf0, t_inf1)
        clipped = water_k < floor
        water_k = np.where(clipped, floor, water_k)

    # Setup at t_k: thermostats and VAV settings from the pre-solve zone means.
    zone_pre = state.zone_temp
    comfort0 = exo.comfort[now]
    heat_sp0, cool_sp0 = exo.heat_sp_k[now], exo.cool_sp_k[now]
    state.mode = devices.thermostat_update(state.mode, zone_pre, heat_sp0, cool_sp0, comfort0, state.comfort_before)
    state.comfort_before = comfort0
    state.zone_sensor = zone_pre
    # Every VAV is in one of four modes, so its settings and discharge are looked up from (B, 4) tables
    # computed with the same functions (and so the same numbers) as per-zone arrays would be.
    mode_index = state.mode.astype(np.intp)
    damper, valve = DAMPER_BY_MODE[mode_index], VALVE_BY_MODE[mode_index]
    state.water_setpoint, state.air_setpoint = water_k, air_k

    # Execute: AHU supply air, solve, shuffle, VAV outputs.
    t_rec0 = th.recirculation(state.temp, t_inf0)
    t_mix0, t_sa0 = devices.ahu_supply_air(t_rec0, t_inf0, air_k, hv)
    discharge_by_mode = devices.vav_discharge(
        np.broadcast_to(DAMPER_BY_MODE, (batch, 4)),
        np.broadcast_to(VALVE_BY_MODE, (batch, 4)),
        t_sa0,
        water_k,
        hv,
        ph.vav_discharge_above_water,
    )
    discharge = np.take_along_axis(discharge_by_mode, mode_index, axis=1)
    q_zone = devices.vav_heat(damper, discharge, zone_pre, hv)
    solve_q = state.zone_q if ph.heat_lag_one_step else q_zone
    temp, iterations, last_delta = th.advance(state.temp, solve_q, t_inf0, state.shuffle_rngs)
    state.temp = temp
    state.zone_q = q_zone
    flow = devices.ahu_flow(damper, hv)
    water_flow = (valve * hv.vav_max_water_flow).sum(axis=1)
    if ph.boiler_return_from_discharge_air:
        return_k = devices.boiler_return_temp(valve, discharge)
    else:
        reheat = valve * hv.vav_max_water_flow * WATER_HEAT_CAPACITY * (water_k[:, None] - t_sa0[:, None])
        return_k = devices.boiler_return_temp_water_side(valve, t_sa0, water_k, reheat, hv)
    state.k = k + 1

    # Observation at t_{k+1}: the boiler sensor ramps; occupancy was drawn at reset.
    begin = state.water_sensor
    state.water_sensor = devices.ramp_water_sensor(begin, water_k, np.full(batch, dt), hv)
    state.tank_change = state.water_sensor - begin
    occ_obs = exo.occupancy_obs[nxt].astype(np.float64)

    # Reward at t_{k+1}.
    zone_post = state.zone_temp = th.zone_means(temp)
    comfort1 = exo.comfort[nxt]
    heat_sp1, cool_sp1 = exo.heat_sp_k[nxt], exo.cool_sp_k[nxt]
    occ = exo.occupancy_reward[now].astype(np.float64)
    t_rec1 = th.recirculation(temp, t_inf1)
    t_mix1, t_sa1 = devices.ahu_supply_air(t_rec1, t_inf1, air_k, hv)
    blower = devices.blower_power(flow, hv)
    q_ahu = devices.ahu_thermal_power(flow, t_sa1, t_mix1)
    pump = devices.pump_power(water_flow, hv)
    supply_water = np.where(water_k > return_k, water_k, return_k)
    below = supply_water < t_inf1
    if below.any():
        b = int(np.flatnonzero(below)[0])
        raise WaterBelowOutsideError(supply_water[b], t_inf1[b], iso_utc(t1[b]), b)
    flow_heat = WATER_HEAT_CAPACITY * water_flow * (supply_water - return_k)
    tank_loss = devices.tank_loss_coefficient(hv) * (supply_water - t_inf1)
    tank_mass = hv.tank_water_capacity_m3 * (1.0 if ph.boiler_tank_without_density else 1000.0)
    tank_heat = WATER_HEAT_CAPACITY * tank_mass * state.tank_change / dt
    gas = np.maximum(flow_heat + tank_loss + tank_heat, 0.0)
    electricity = blower + np.abs(q_ahu) + pump

    price_e, price_g, co2_e = exo.price_e[now], exo.price_g[now], exo.co2_e[now]
    co2_g = tariffs.gas_co2_kg_per_j()
    rc = building.reward
    elec_c = np.minimum(electricity, rc.max_electricity_rate_w)
    gas_c = np.minimum(gas, rc.max_natural_gas_rate_w)
    c2 = (price_e * elec_c + price_g * gas_c) / (
        price_e * rc.max_electricity_rate_w + price_g * rc.max_natural_gas_rate_w
    )
    c3 = (co2_e * elec_c + co2_g * gas_c) / (co2_e * rc.max_electricity_rate_w + co2_g * rc.max_natural_gas_rate_w)
    c1, productivity = productivity_regret(zone_post, occ, heat_sp1, cool_sp1, dt, rc)
    occupied = occ > 0
    outside = (zone_post < heat_sp1[:, None]) | (zone_post > cool_sp1[:, None])

    return {
        "t_start": t0,
        "t_end": t1,
        "iterations": iterations,
        "jacobi_final_max_delta": last_delta,
        "outside_temp_solve": t_inf0,
        "t_rec_solve": t_rec0,
        "t_mix_solve": t_mix0,
        "t_supply_air_solve": t_sa0,
        "outside_temp_reward": t_inf1,
        "t_rec_reward": t_rec1,
        "t_mix_reward": t_mix1,
        "t_supply_air_reward": t_sa1,
        "water_setpoint_k": water_k,
        "water_clipped": clipped,
        "air_setpoint_k": air_k,
        "zone_temp_pre": zone_pre,
        "zone_temp_post": zone_post,
        "tstat_mode": state.mode.copy(),
        "damper": damper,
        "reheat_valve": valve,
        "q_zone_w": q_zone,
        "zone_discharge_air_temp": discharge,
        "ahu_air_flow": flow,
        "blower_power_w": blower,
        "q_ahu_w": q_ahu,
        "pump_power_w": pump,
        "boiler_gas_w": gas,
        "electricity_rate_w": electricity,
        "boiler_return_water_temp": return_k,
        "boiler_total_water_flow": water_flow,
        "boiler_heating_request_count": valve.sum(axis=1),
        "boiler_supply_water_sensor": state.water_sensor.copy(),
        "occupancy_obs": occ_obs,
        "occupancy_reward": occ,
        "comfort_mode_tk": comfort0,
        "comfort_mode_tk1": comfort1,
        "heating_sp_reward": heat_sp1,
        "cooling_sp_reward": cool_sp1,
        "C1": c1,
        "C2": c2,
        "C3": c3,
        "reward": regret_reward(c1, c2, c3, occ, rc),
        "electricity_cost_usd": price_e * electricity * dt,
        "electricity_cost_capped_usd": price_e * elec_c * dt,
        "gas_cost_usd": price_g * gas * dt,
        "co2_kg": (co2_e * electricity + co2_g * gas) * dt,
        "co2_capped_kg": (co2_e * elec_c + co2_g * gas_c) * dt,
        "productivity_usd": productivity,
        "occupied_zones": occupied.sum(axis=1),
        "comfort_violations": (occupied & outside).sum(axis=1),
    }
