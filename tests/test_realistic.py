"""The realistic physics profile: internal gains, the sized plant and its sizing, and the profile end to end."""

from __future__ import annotations

import numpy as np
import pytest

from sbdata.sim.config import AIR_HEAT_CAPACITY, WATER_HEAT_CAPACITY, GainsConfig, PlantConfig
from sbdata.sim.inputs.clock import parse_time
from sbdata.sim.inputs.gains import internal_gains
from sbdata.sim.inputs.weather import SinusoidWeather
from sbdata.sim.physics import Physics
from sbdata.sim.plan.plan_generator import generate_sb1_plan
from sbdata.sim.profiles import REALISTIC_BUILDING, get_profile
from sbdata.sim.simulator import make_building, reset, step
from sbdata.sim.sizing import steady_zone_heat
from sbdata.sim.thermal.implicit import heat_balance, implicit_step

WINTER = parse_time("2023-01-11T00:00", "US/Pacific")  # a Wednesday


@pytest.fixture(scope="module")
def building():
    plan = generate_sb1_plan(scale=0.3, cell_size_m=REALISTIC_BUILDING.cell_size_m)
    return make_building(plan, SinusoidWeather(273.15, 283.15), physics="realistic")


def test_gains_follow_the_doe_schedules_and_the_zone_areas():
    cfg = GainsConfig()
    ten = parse_time("2023-01-11T10:00", "US/Pacific")  # a work day, 10:00
    sunday = parse_time("2023-01-15T10:00", "US/Pacific")
    t = np.array([[ten, sunday]])
    occupants = np.array([[[1, 0], [0, 0]]], np.uint8)  # zone 0 has its occupant in at 10:00
    area = np.array([37.16, 100.0])
    heat, electricity = internal_gains(t, occupants, 1, area, cfg, "US/Pacific")
    work = 6.89 * 0.7761 + 8.07 * 0.8578
    rest = 6.89 * 0.0431 + 8.07 * 0.2859
    assert heat[0, 0] == pytest.approx([work * 37.16 + 70.0 * 2.0, work * 100.0])
    assert heat[0, 1] == pytest.approx([rest * 37.16, rest * 100.0])
    assert electricity[0] == pytest.approx([work * 137.16, rest * 137.16])
    # four occupants a zone, two in: half the design density's people
    half = internal_gains(t[:, :1], np.array([[[2, 0]]], np.uint8), 4, area, cfg, "US/Pacific")[0]
    assert half[0, 0, 0] == pytest.approx(work * 37.16 + 70.0 * 1.0)


def test_the_steady_state_sizing_loads_are_the_buildings_own(building):
    """A zone's steady heat need is linear in the indoor-outdoor difference, zero without one, and is a fixed
    point of the exact step: with that heat in, the field stays where it is."""
    grid, fp = building.thermal.implicit, building.floorplan
    at_20 = steady_zone_heat(grid, fp, 294.0, 274.0)
    assert np.all(at_20 > -1e-6) and at_20.max() > 0  # zones with no outside wall lose nothing
    assert at_20 == pytest.approx(2 * steady_zone_heat(grid, fp, 294.0, 284.0), rel=1e-9, abs=1e-6)
    assert np.allclose(steady_zone_heat(grid, fp, 290.0, 290.0), 0.0, atol=1e-6)
    expected = np.maximum(at_20, 0) * (294.0 - 273.15) / 20 * 1.25  # the design day: 273.15 K outside
    assert building.terminals.heating_load_w == pytest.approx(expected, rel=1e-9, abs=1e-6)
    assert np.all(building.terminals.cooling_load_w > 0) and np.all(building.terminals.air_flow > 0)


def test_a_step_of_the_realistic_building_conserves_energy_and_pays_for_its_heat(building):
    state = reset(building, WINTER + 6 * 3600, batch=2, initial_temp=292.0, seeds=[0, 1])
    before = (state.temp.copy(), state.mass.copy())
    sensor_before = state.water_sensor.copy()
    out = step(building, state, water_k=[350.0, 330.0], air_k=[291.0, 287.0])
    th = building.thermal
    zone_heat = out["q_zone_w"] + out["gains_w"]
    q = np.zeros((2, th.implicit.shape[0] * th.implicit.shape[1]))
    q[:, th.diffuser_cells] = zone_heat[:, th.diffuser_zone] * th.diffuser_share
    balance = heat_balance(th.implicit, before, (state.temp, state.mass), q.reshape(state.temp.shape),
                           out["outside_temp_solve"])  # fmt: skip
    scale = np.abs(balance["stored_air"]) + np.abs(balance["stored_mass"]) + np.abs(balance["lost"])
    assert np.all(np.abs(balance["residual"]) <= 1e-9 * scale)
    # the coils' heat to the air is what the water gave and what the boiler must replace (over its efficiency)
    heating = out["tstat_mode"] == 1
    assert heating.any()
    terminals = building.terminals
    air = out["damper"] * terminals.air_flow  # the boxes modulate: their damper and valve as fractions
    assert np.all((0.0 <= out["damper"]) & (out["damper"] <= 1.0) & (0.0 <= out["reheat_valve"]))
    assert np.all(out["reheat_valve"] <= 1.0) and np.all(out["reheat_valve"][~heating] == 0.0)
    coil = np.where(
        heating, air * AIR_HEAT_CAPACITY * (out["zone_discharge_air_temp"] - out["t_supply_air_solve"][:, None]), 0.0
    )
    water = (out["reheat_valve"] * terminals.water_flow).sum(axis=1)
    # heating, a box's PI loop asks for the heat that brings its air to the comfort window's middle (its first
    # step: the integral is the error itself) and gives at most that; its integral holds where it gave less
    mid = 0.5 * sum(building.schedule.comfort_window_k)
    error = mid - out["zone_temp_pre"]
    plant = building.plant
    asked = plant.vav_gain * terminals.air_capacity_j_k / 300.0 * error * (1.0 + 1.0 / plant.vav_integral_steps)
    assert np.all(out["q_zone_w"][heating] <= asked[heating] + 1e-6)
    met = heating & np.isclose(out["q_zone_w"], asked)
    assert met.any() and np.allclose(state.vav_integral[met], error[met])
    assert np.all(state.vav_integral[heating & ~met] == 0.0) and np.all(state.vav_integral >= -1e-12)
    assert np.allclose(water * WATER_HEAT_CAPACITY * (out["water_setpoint_k"] - out["boiler_return_water_temp"]),
                       coil.sum(axis=1))  # fmt: skip
    # the boiler also keeps its tank: its loss to outside and the heat the tank water gains (< 0 while it cools)
    hv = building.hvac
    supply = np.maximum(out["water_setpoint_k"], out["boiler_return_water_temp"])
    tank = 4180.0 * hv.tank_water_capacity_m3 * 1000.0 * (out["boiler_supply_water_sensor"] - sensor_before) / 300.0
    loss = 6.250794 * (supply - out["outside_temp_reward"])  # W/K: the tank's insulation (sbsim's SB1 tank)
    to_water = np.maximum(coil.sum(axis=1) + loss + tank, 0.0)
    burned = out["boiler_gas_w"] * building.plant.boiler_efficiency
    assert np.allclose(burned, to_water + np.maximum(out["q_ahu_w"], 0), rtol=1e-6)
    hottest = np.maximum(out["water_setpoint_k"], out["t_supply_air_solve"])[:, None]
    assert np.all(out["zone_discharge_air_temp"] <= hottest + 1e-9)
    # the supply air is the action's setpoint; the pump lifts the water's volume (m3/s) by its head over its
    # efficiency (sbsim's counts kg/s as m3/s: 1,800 W for each heating VAV's 0.03 kg/s)
    assert np.array_equal(out["t_supply_air_solve"], [291.0, 287.0])
    plant = building.plant
    assert np.allclose(out["pump_power_w"], water / 1000.0 * 1000.0 * 9.8 * plant.pump_head_m / plant.pump_efficiency)


def test_the_profiles_name_their_physics_and_keep_sbsims_building():
    assert get_profile("sbsim").physics == Physics.sbsim() and get_profile("realistic").physics == Physics.realistic()
    assert Physics.named("realistic").solver == "direct"
    plan = generate_sb1_plan(scale=0.15)
    a = make_building(plan, SinusoidWeather(288.15, 293.15), physics="sbsim")
    b = make_building(plan, SinusoidWeather(288.15, 293.15), physics=Physics.sbsim())
    assert a.config == b.config and a.terminals is None and a.thermal.implicit is None
    with pytest.raises(ValueError, match="unknown physics 'real'"):
        get_profile("real")


@pytest.mark.parametrize(
    ("make", "message"),
    [
        (lambda: GainsConfig(lighting_w_per_m2=-1.0), "lighting_w_per_m2 must be a finite number >= 0, got -1.0"),
        (lambda: GainsConfig(plug_work_day=(0.5,) * 23), "plug_work_day must be 24 hourly fractions"),
        (lambda: PlantConfig(cooling_cop=0.0), "cooling_cop must be a positive number, got 0.0"),
        (lambda: PlantConfig(boiler_efficiency=1.2), "boiler_efficiency must be in \\(0, 1\\], got 1.2"),
        (lambda: Physics(solver="direct"), "solver 'direct' solves the exact step"),
        (lambda: Physics(interior_mass=True), "interior_mass is a part of the exact implicit step"),
        (lambda: Physics(interior_radiation=True), "interior_radiation is a part of the exact implicit step"),
        (lambda: Physics(plant="heat-pump"), "unknown plant 'heat-pump'"),
    ],
)
def test_bad_settings_are_one_line_errors_naming_the_value(make, message):
    with pytest.raises(ValueError, match=message):
        make()


def test_the_direct_step_and_the_simulators_grid_agree(building):
    """The simulator's grid step is `implicit_step` on the building's factor (then the in-room shuffle)."""
    state = reset(building, WINTER, batch=1, initial_temp=293.0, seeds=[3])
    th = building.thermal
    q = np.zeros((1, *th.floorplan.shape))
    new, new_mass = implicit_step(th.implicit, state.temp, state.mass, q, np.array([273.15]))
    shuffled, shuffled_mass, _, _ = th.advance_with_mass(
        state.temp, state.mass, np.zeros((1, th.n_zones)), np.array([273.15]), [np.random.default_rng(0)]
    )
    assert np.array_equal(shuffled_mass, new_mass)
    assert np.allclose(np.sort(shuffled.ravel()), np.sort(new.ravel()))  # a shuffle only swaps CVs


@pytest.mark.parametrize(
    "part",
    [
        {"series_faces": False},
        {"interior_mass": False},
        {"internal_gains": False},
        {"plant": "sbsim"},
        {"interior_radiation": True},  # off in the profile for now: switched on, it changes the day too
        {"solver": "jacobi", "series_faces": False, "interior_mass": False, "plant": "sbsim"},
    ],
)
def test_every_part_of_the_realistic_profile_changes_numbers(part):
    """Each realistic part is a real switch: the profile without it runs another day (`PROFILE_PARTS`)."""
    from sbdata.sim.physics import PROFILE_PARTS

    assert set(part) <= set(PROFILE_PARTS)
    plan = generate_sb1_plan(scale=0.3, cell_size_m=REALISTIC_BUILDING.cell_size_m)
    weather = SinusoidWeather(273.15, 283.15)
    full = make_building(plan, weather, physics=Physics.realistic(), config=REALISTIC_BUILDING)
    less = make_building(plan, weather, physics=Physics.realistic().replace(**part), config=REALISTIC_BUILDING)
    start = WINTER + 7 * 3600  # a work-day morning: people in, lights on, zones heating
    a, b = reset(full, start, 1, 292.0, seeds=[0]), reset(less, start, 1, 292.0, seeds=[0])
    for _ in range(6):
        oa, ob = step(full, a, 340.0, 290.0), step(less, b, 340.0, 290.0)
    keys = ("zone_temp_post", "electricity_cost_usd", "gas_cost_usd")
    assert any(not np.allclose(oa[k], ob[k], rtol=1e-9, atol=0) for k in keys), part


# Upstream sbsim's air_source_heat_pump_test.py: nominal COP 3.2 at 7 C, clamped to [1, 5].
@pytest.mark.parametrize(("outside_k", "cop"), [(280.15, 3.2), (273.15, 2.85), (253.15, 1.85), (200.0, 1.0),
                                                (330.0, 5.0)])  # fmt: skip
def test_the_heat_pumps_cop_is_upstreams(outside_k, cop):
    from sbdata.sim.hvac.sized import heat_pump_cop

    assert heat_pump_cop(outside_k, 3.2) == pytest.approx(cop, abs=1e-12)


def test_the_heat_pumps_power_is_upstreams_up_to_its_capacity_and_a_backup_heater_beyond():
    from sbdata.sim.hvac.sized import heat_pump_power

    # upstream's normal case: 0.002 m3/s of water from 308.15 K to its 313.15 K setpoint at 7 C outdoors
    heat = 0.002 * 1000.0 * WATER_HEAT_CAPACITY * 5.0
    assert heat_pump_power(heat, 280.15, 3.2, 180_000.0) == pytest.approx(13_062.5, abs=1e-9)
    # upstream's capped case (0.05 m3/s from 280.15 K): the heat pump gives its 180 kW for 56,250 W; the rest,
    # which upstream delivers for nothing, comes from the backup heater at COP 1
    heat = 0.05 * 1000.0 * WATER_HEAT_CAPACITY * 33.0
    assert heat_pump_power(heat, 280.15, 3.2, 180_000.0) == pytest.approx(56_250.0 + heat - 180_000.0, rel=1e-12)
    assert heat_pump_power(0.0, 280.15, 3.2, 180_000.0) == 0.0


def test_the_heat_pump_bills_electricity_for_the_boilers_heat(building):
    """The same step on a heat pump: the same zones and coils, no gas, and the heat the boiler would have given the
    water (less its tank's loss and warming, plus the heat pump's casing loss) billed as electricity over the COP."""
    import dataclasses

    hp = dataclasses.replace(building, plant=dataclasses.replace(building.plant, heat_source="heat_pump"))
    outs = []
    for b in (building, hp):
        state = reset(b, WINTER + 6 * 3600, batch=2, initial_temp=292.0, seeds=[0, 1])
        outs.append(step(b, state, water_k=[350.0, 330.0], air_k=[291.0, 287.0]))
    boiler, pump = outs
    assert np.array_equal(boiler["zone_temp_post"], pump["zone_temp_post"])
    assert np.all(pump["boiler_gas_w"] == 0.0) and np.all(boiler["boiler_gas_w"] > 0.0)
    assert np.array_equal(pump["boiler_supply_water_sensor"], [350.0, 330.0])  # no tank to warm up
    t_out = pump["outside_temp_reward"]
    supply = np.maximum(pump["water_setpoint_k"], pump["boiler_return_water_temp"])
    to_water = WATER_HEAT_CAPACITY * pump["boiler_total_water_flow"] * (supply - pump["boiler_return_water_temp"])
    heat = to_water + 22.4 * (supply - t_out) + np.maximum(pump["q_ahu_w"], 0.0)
    cop = np.clip(3.2 + 0.05 * (t_out - 280.15), 1.0, 5.0)
    heating = pump["electricity_rate_w"] - boiler["electricity_rate_w"]
    assert heat.max() < 180_000.0 and np.allclose(heating, heat / cop, rtol=1e-12)


@pytest.mark.parametrize(
    ("field", "value", "message"),
    [
        ("heat_pump_cop", 0.0, "heat_pump_cop must be a positive number, got 0.0"),
        ("heat_pump_cop", -2.0, "heat_pump_cop must be a positive number, got -2.0"),
        ("heat_pump_capacity_w", float("inf"), "heat_pump_capacity_w must be a positive number, got inf"),
        ("heat_pump_capacity_w", -1.0, "heat_pump_capacity_w must be a positive number, got -1.0"),
        ("heat_source", "gas", "unknown heat_source 'gas': allowed are boiler, heat_pump"),
    ],
)
def test_bad_heat_pump_settings_are_one_line_errors(field, value, message):
    with pytest.raises(ValueError, match=message):
        PlantConfig(**{field: value})
