"""The grid-fidelity SB1 simulator: a static `Building`, a batched `SimState`, and `step`.

One `step` advances B copies of the building by one 300 s step in sbsim's order (spec §1.2):
thermostats and VAVs from the pre-solve zone means at t_k; the new setpoints; the AHU supply air
from the pre-solve whole-grid mean and T_inf(t_k); the Jacobi solve with the previous step's VAV
heat; the within-room shuffle; the VAV outputs (the next step's heat); then the observation-time
boiler sensor and occupancy query at t_k, and the reward-time accounting at t_{k+1}. The devices,
accounting and reward run in the compiled batch kernels of `sbdata.sim.hvac.step_kernels`; the thermal
model (the grid, or the fitted zone network) advances the temperatures.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from sbdata.sim.config import (
    BuildingConfig,
    GainsConfig,
    HvacConfig,
    OccupancyConfig,
    PlantConfig,
    RewardConfig,
    ScheduleConfig,
)
from sbdata.sim.errors import SetpointError, SimulationError, WaterBelowOutsideError
from sbdata.sim.hvac.sized import plant_constants, sized_plant, sized_setup
from sbdata.sim.hvac.step_kernels import (
    ACCOUNTING_ROWS,
    costs_and_comfort,
    hvac_setup,
    plant,
    reward_into,
    step_constants,
)
from sbdata.sim.inputs.clock import iso_utc, parse_time
from sbdata.sim.inputs.exogenous import Exogenous, exogenous
from sbdata.sim.inputs.solar import SolarConfig, facade_windows, solar_gains_w
from sbdata.sim.inputs.weather import Weather
from sbdata.sim.physics import Physics
from sbdata.sim.plan.floorplan import FloorPlan, preprocess_plan
from sbdata.sim.profiles import get_profile
from sbdata.sim.sizing import Terminals, size_terminals
from sbdata.sim.thermal.grid_model import GridModel, build_grid_model
from sbdata.sim.thermal.implicit import build_implicit_grid
from sbdata.sim.thermal.projection import ProjectedModel
from sbdata.sim.thermal.zone_model import ZoneModel, ZoneParams

ThermalModel = GridModel | ZoneModel | ProjectedModel

# The sized plant's cooling design sun: every 15 minutes of the 21st of each month of 2023 under a clear sky (local
# days, US/Pacific), UTC seconds. A south façade's peak is a winter one (1.8x July's on 12 January here): ASHRAE's
# cooling loads take each exposure's peak over the months.
DESIGN_SUN_DAYS_UTC = np.concatenate(
    [parse_time(f"2023-{m:02d}-21T00:00", "US/Pacific") + 900.0 * np.arange(96) for m in range(1, 13)]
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
    gains: GainsConfig = field(default_factory=GainsConfig)  # with Physics.internal_gains only
    plant: PlantConfig = field(default_factory=PlantConfig)  # with Physics.plant == "sized" only
    terminals: Terminals | None = None  # the sized plant's VAV boxes (`sbdata.sim.sizing`)
    solar: SolarConfig = field(default_factory=SolarConfig)  # with Physics.solar_gains only

    @cached_property
    def windows(self) -> np.ndarray:
        """(Z, 4) window area (m2) of each zone on the plan's top, right, bottom and left façades."""
        return facade_windows(self.floorplan, self.config.floor_height_m, self.solar.window_to_wall_ratio)

    @property
    def n_zones(self) -> int:
        return self.floorplan.n_zones

    @property
    def dt(self) -> float:
        return self.config.time_step_s

    @property
    def fidelity(self) -> str:
        return self.thermal.fidelity

    @cached_property
    def constants(self) -> np.ndarray:
        """The device, tariff and reward constants of a step as the step kernels take them (`StepConstants`)."""
        return np.array(step_constants(self.dt, self.hvac, self.physics, self.reward), np.float64)

    @cached_property
    def plant_constants(self) -> np.ndarray | None:
        """The sized plant's constants (`sbdata.sim.hvac.sized.plant_constants`), None for sbsim's plant."""
        if self.terminals is None:
            return None
        return plant_constants(self.plant, self.hvac, float(self.terminals.air_flow.sum()), self.dt)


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
    zone_params: ZoneParams | ProjectedModel | None = None,
    gains: GainsConfig | None = None,
    plant: PlantConfig | None = None,
    solar: SolarConfig | None = None,
) -> Building:
    """Preprocess `plan` (sbsim's 0/1/2 codes) and build its thermal model.

    physics: a profile's name ("sbsim", "corrected", "realistic": `sbdata.sim.profiles`), whose building, plant
    and gains configurations stand in for those not given, or a `Physics` (with the defaults' configurations).
    fidelity: "grid" (sbsim's control-volume grid) or "zone" (the reduced-order network fitted to
    the grid; needs `zone_params`, see `sbdata.sim.thermal.zone_model`, or a `ProjectedModel` of the grid's
    system, `sbdata.sim.thermal.projection`).
    """
    if not isinstance(physics, Physics):
        profile = get_profile(physics)
        physics, config = profile.physics, config or profile.building
        plant, gains = plant or profile.plant, gains or profile.gains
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
    elif fidelity == "zone" and isinstance(zone_params, ProjectedModel):
        if zone_params.shape != fp.shape or zone_params.n_zones != fp.n_zones:
            raise ValueError(
                f"the projected zone model is of a {zone_params.shape} grid of {zone_params.n_zones} zones; this "
                f"plan is {fp.shape} with {fp.n_zones} zones"
            )
        thermal = zone_params
    elif fidelity == "zone":
        if zone_params is None:
            raise ValueError("fidelity 'zone' needs zone_params (fitted with sbdata.sim.zone_fit)")
        thermal = ZoneModel.from_params(zone_params, fp)
    else:
        raise ValueError(f"unknown fidelity {fidelity!r}: allowed are 'grid' and 'zone'")
    gains = gains or GainsConfig()
    plant = plant or PlantConfig()
    schedule = schedule or ScheduleConfig()
    solar = solar or SolarConfig()
    terminals = None
    if physics.plant == "sized":  # sized on the exact step's steady state, whatever the fidelity that runs
        grid = thermal.implicit if fidelity == "grid" else None
        faces = "series" if physics.series_faces else "owner"
        grid = grid or build_implicit_grid(fp, config, None, faces, physics.interior_radiation)
        peak_gains = gains if physics.internal_gains else None
        sun = None
        if physics.solar_gains:
            windows = facade_windows(fp, config.floor_height_m, solar.window_to_wall_ratio)
            sun = solar_gains_w(DESIGN_SUN_DAYS_UTC, windows, solar).max(axis=0)
        terminals = size_terminals(grid, fp, plant, schedule.comfort_window_k, peak_gains, sun)
    return Building(
        floorplan=fp,
        thermal=thermal,
        weather=weather,
        physics=physics,
        config=config,
        hvac=hvac or HvacConfig(),
        schedule=schedule,
        occupancy=occupancy or OccupancyConfig(),
        reward=reward or RewardConfig(),
        gains=gains,
        plant=plant,
        terminals=terminals,
        solar=solar,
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
    t_rec: np.ndarray  # (B,) air-handler return temperature of `temp` at this step's outdoor temperature (K)
    zone_sensor: np.ndarray  # (B, Z) the VAVs' zone_air_temperature reading (0 K at reset)
    water_setpoint: np.ndarray  # (B,) boiler setpoint in force
    air_setpoint: np.ndarray  # (B,) AHU heating supply-air setpoint in force
    water_sensor: np.ndarray  # (B,) boiler supply-water sensor (ramped)
    tank_change: np.ndarray  # (B,) sensor change at the last read (K)
    exo: Exogenous  # the episode's time, weather, tariffs and occupants
    shuffle_rngs: list[np.random.Generator]  # the grid's within-room shuffle, one per building (zone: none)
    mass: np.ndarray | None = None  # (B, N) interior-mass nodes of the direct solve (Physics.interior_mass), K
    vav_integral: np.ndarray | None = None  # (B, Z) the sized VAV boxes' PI integrals (Physics.plant "sized"), K·steps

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
        building.gains if building.physics.internal_gains else None,
        building.floorplan.zone_cell_counts * building.config.cell_size_m**2,
        (building.solar, building.windows) if building.physics.solar_gains else None,
    )
    return SimState(
        k=np.zeros(batch, np.int64),
        temp=temp,
        zone_q=np.zeros((batch, z)),
        mode=np.zeros((batch, z), np.int8),
        comfort_before=np.zeros(batch, bool),
        zone_temp=building.thermal.zone_means(temp),
        t_rec=building.thermal.recirculation(temp, exo.outside_k[:, 0]),
        zone_sensor=np.zeros((batch, z)),
        water_setpoint=np.full(batch, hv.boiler_reset_setpoint_k),
        air_setpoint=np.full(batch, 285.0),
        water_sensor=np.full(batch, hv.boiler_reset_setpoint_k),
        tank_change=np.zeros(batch),
        exo=exo,
        shuffle_rngs=[np.random.default_rng(s) for s in seeds] if building.fidelity == "grid" else [],
        mass=building.thermal.initial_mass(temp),
        vav_integral=None if building.terminals is None else np.zeros((batch, z)),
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
    ph, th = building.physics, building.thermal
    batch = state.batch
    water_k, air_k = check_setpoints(water_k, air_k, batch)
    k = state.k
    exo = state.exo
    k_min, k_max = k.min(), k.max()
    if k_max >= exo.n_steps:
        b = int(np.flatnonzero(k >= exo.n_steps)[0])
        raise SimulationError(f"building {b} has finished its {exo.n_steps}-step episode: reset it before stepping")
    # Index of each episode's current step: a plain column when every episode is at the same step.
    if k_min == k_max:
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

    # Setup at t_k: thermostats, VAVs and the AHU supply air from the pre-solve zone means.
    c = building.constants
    zone_pre = state.zone_temp
    comfort0 = exo.comfort[now]
    t_rec0 = state.t_rec
    setup_in = (state.mode, zone_pre, exo.heat_sp_k[now], exo.cool_sp_k[now], comfort0, state.comfort_before, t_rec0,
                t_inf0, water_k, air_k)  # fmt: skip
    terminals = building.terminals
    if terminals is None:
        setup = hvac_setup(batch)(*setup_in, c)
    else:
        setup = sized_setup(batch)(
            *setup_in,
            terminals.air_flow,
            terminals.water_flow,
            terminals.air_capacity_j_k,
            state.vav_integral,
            building.plant_constants,
        )
    mode, damper, valve, discharge, q_zone, t_mix0, t_sa0, flow, water_flow, return_k, requests = setup
    state.mode, state.comfort_before, state.zone_sensor = mode, comfort0, zone_pre
    state.water_setpoint, state.air_setpoint = water_k, air_k

    # Execute: the solve (with the previous step's VAV heat in sbsim), the shuffle.
    solve_q = state.zone_q if ph.heat_lag_one_step else q_zone
    if exo.gains_w is not None:
        solve_q = solve_q + exo.gains_w[now]
    if state.mass is None:
        temp, iterations, last_delta = th.advance(state.temp, solve_q, t_inf0, state.shuffle_rngs)
    else:
        temp, state.mass, iterations, last_delta = th.advance_with_mass(
            state.temp, state.mass, solve_q, t_inf0, state.shuffle_rngs
        )
    state.temp, state.zone_q = temp, q_zone
    state.k = k + 1

    # Observation and reward at t_{k+1}: the boiler sensor ramps (occupancy was drawn at reset).
    zone_post = state.zone_temp = th.zone_means(temp)
    heat_sp1, cool_sp1 = exo.heat_sp_k[nxt], exo.cool_sp_k[nxt]
    occupancy = exo.occupancy_reward[now]
    t_rec1 = state.t_rec = th.recirculation(temp, t_inf1)
    plant_in = (t_rec1, t_inf1, air_k, water_k, flow, water_flow, return_k, state.water_sensor)
    if terminals is None:
        acc = plant(batch)(*plant_in, c)
    else:
        acc = sized_plant(batch)(*plant_in, building.plant_constants)
    occupied, violations, exponents = costs_and_comfort(batch)(
        acc, zone_post, occupancy, exo.occupancy_obs[nxt], heat_sp1, cool_sp1, exo.price_e[now], exo.price_g[now],
        exo.co2_e[now], c,
    )  # fmt: skip
    reward_into(batch)(acc, zone_post, occupancy, heat_sp1, cool_sp1, exponents, c)
    a = dict(zip(ACCOUNTING_ROWS, acc, strict=True))
    state.water_sensor, state.tank_change = a["water_sensor_k"], a["tank_change_k"]
    below = a["supply_water_k"] < t_inf1
    if below.any():
        b = int(np.flatnonzero(below)[0])
        raise WaterBelowOutsideError(a["supply_water_k"][b], t_inf1[b], iso_utc(t1[b]), b)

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
        "t_mix_reward": a["t_mix_reward"],
        "t_supply_air_reward": a["t_supply_air_reward"],
        "water_setpoint_k": water_k,
        "water_clipped": clipped,
        "air_setpoint_k": air_k,
        "zone_temp_pre": zone_pre,
        "zone_temp_post": zone_post,
        "mean_zone_temp_k": a["mean_zone_temp_k"],
        "min_zone_temp_k": a["min_zone_temp_k"],
        "max_zone_temp_k": a["max_zone_temp_k"],
        "tstat_mode": mode.copy(),
        "damper": damper,
        "reheat_valve": valve,
        "q_zone_w": q_zone,
        "zone_discharge_air_temp": discharge,
        "ahu_air_flow": flow,
        "blower_power_w": a["blower_power_w"],
        "q_ahu_w": a["q_ahu_w"],
        "pump_power_w": a["pump_power_w"],
        "boiler_gas_w": a["boiler_gas_w"],
        "electricity_rate_w": a["electricity_rate_w"],
        "boiler_return_water_temp": return_k,
        "boiler_total_water_flow": water_flow,
        "boiler_heating_request_count": requests,
        "boiler_supply_water_sensor": state.water_sensor.copy(),
        "occupancy_obs": exo.occupancy_obs[nxt],
        "occupancy_reward": occupancy,
        "occupants_obs": a["occupants_obs"],
        "occupants_reward": a["occupants_reward"],
        "comfort_mode_tk": comfort0,
        "comfort_mode_tk1": exo.comfort[nxt],
        "heating_sp_reward": heat_sp1,
        "cooling_sp_reward": cool_sp1,
        "C1": a["C1"],
        "C2": a["C2"],
        "C3": a["C3"],
        "reward": a["reward"],
        "electricity_cost_usd": a["electricity_cost_usd"],
        "electricity_cost_capped_usd": a["electricity_cost_capped_usd"],
        "gas_cost_usd": a["gas_cost_usd"],
        "co2_kg": a["co2_kg"],
        "co2_capped_kg": a["co2_capped_kg"],
        "productivity_usd": a["productivity_usd"],
        "occupied_zones": occupied,
        "comfort_violations": violations,
        **_gains(exo, now),
    }


def _gains(exo: Exogenous, now) -> dict[str, np.ndarray]:
    """The step's gains (`Physics.internal_gains`, `solar_gains`): heat into each zone (B, Z) and lighting and
    plug electricity (B,), W; nothing without them."""
    if exo.gains_w is None:
        return {}
    electricity = np.zeros_like(exo.t[now]) if exo.gains_electricity_w is None else exo.gains_electricity_w[now]
    return {"gains_w": exo.gains_w[now], "gains_electricity_w": electricity}
