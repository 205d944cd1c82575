"""The grid's direct solve projected onto nodes and modes (`sbdata.sim.thermal.projection`)."""

from __future__ import annotations

import dataclasses
import json
import pickle

import numpy as np
import pytest
import scipy.sparse as sp

from sbdata.fit_zone import POLICY_NAMES, closed_loop, fit_policies
from sbdata.scenarios import DATA_DIR, ScenarioError, day_reset_fields, get_scenario, zone_params_path
from sbdata.scenarios import build as build_building
from sbdata.sim.inputs.clock import parse_time
from sbdata.sim.inputs.weather import SinusoidWeather
from sbdata.sim.physics import Physics
from sbdata.sim.plan.plan_generator import generate_sb1_plan
from sbdata.sim.profiles import REALISTIC_BUILDING
from sbdata.sim.simulator import make_building, reset, step
from sbdata.sim.thermal.projection import ProjectedModel, coupled_system, project
from sbdata.sim.thermal.zone_model import cell_nodes
from sbdata.sim.zone_fit import node_residuals, record, residual_modes

START = parse_time("2023-01-12T06:00", "US/Pacific")


@pytest.fixture(scope="module")
def building():
    """A small realistic building without its within-room shuffle (the projection models conduction only)."""
    plan = generate_sb1_plan(scale=0.3, cell_size_m=REALISTIC_BUILDING.cell_size_m)
    physics = Physics.realistic().replace(shuffle_probability=0.0)
    return make_building(plan, SinusoidWeather(273.15, 283.15), physics=physics)


def test_the_whole_basis_is_the_grid_itself(building):
    """Projected on every unknown, the model is the direct solve: fed the grid's heat and weather, it follows the
    grid's zone means and mass to rounding."""
    ig = building.thermal.implicit
    _, _, with_mass = coupled_system(building.thermal)
    model = project(building.thermal, basis=sp.identity(ig.n + len(with_mass), format="csr"))
    state = reset(building, START, 2, 294.0, seeds=[0, 1], n_steps=24)
    x = model.initial(294.0, 2)
    for _ in range(24):
        o = step(building, state, np.array([330.0, 350.0]), np.array([288.0, 295.0]))
        x, _, _ = model.advance(x, o["q_zone_w"] + o["gains_w"], o["outside_temp_solve"])
        np.testing.assert_allclose(model.zone_means(x), o["zone_temp_post"], atol=1e-8)
    np.testing.assert_allclose(x[:, ig.n :], state.mass[:, with_mass], atol=1e-8)


def test_a_projection_is_stable_and_keeps_a_building_at_the_outside_temperature(building):
    """V^T M V and V^T S V are symmetric positive definite, so every eigenvalue of a step lies in (0, 1]; a
    building at the outdoor temperature with no heat stays there."""
    model = project(building.thermal, walls="zones")
    a = model.factor.solve(model.storage.toarray())
    assert np.all(np.abs(np.linalg.eigvals(a)) <= 1.0 + 1e-9)
    x = model.initial(281.0, 1)
    np.testing.assert_allclose(x, 281.0)
    for _ in range(5):
        x, _, _ = model.advance(x, np.zeros((1, building.n_zones)), np.full(1, 281.0))
    np.testing.assert_allclose(x, 281.0, atol=1e-9)
    np.testing.assert_allclose(model.recirculation(x, np.full(1, 281.0)), 281.0)


def test_modes_join_the_nodes_and_a_uniform_field_has_none(building):
    """With modes the state is the nodes, then one coefficient per mode on the air and walls and one on the mass;
    a uniform field maps to its temperature on every node and 0 on every mode."""
    cell_node, zl = cell_nodes(building.floorplan)
    snaps = []

    def keep(k: int, fields: np.ndarray) -> None:
        snaps.append(node_residuals(cell_node, len(zl), fields))

    record(building, START, 294.0, fit_policies()[:2], 12, snapshot=keep)
    modes = residual_modes(cell_node, zl[:, 0], np.concatenate(snaps), 1)
    plain, with_modes = project(building.thermal, walls="zones"), project(building.thermal, modes=modes, walls="zones")
    assert with_modes.n == plain.n + 2 * modes.shape[0]
    state = with_modes.field_to_nodes(np.full(building.floorplan.shape, 290.0))[0]
    np.testing.assert_allclose(state[: plain.n], 290.0)
    np.testing.assert_allclose(state[plain.n :], 0.0, atol=1e-9)


def test_a_projected_model_runs_as_the_zone_fidelity(building):
    """Swapped in for a building's thermal model, it runs the simulator's step: thermostats, VAVs and plant."""
    projected = dataclasses.replace(building, thermal=project(building.thermal, walls="zones"))
    state = reset(projected, START, 1, 294.0, n_steps=12)
    grid_state = reset(building, START, 1, 294.0, n_steps=12)
    for _ in range(12):
        o = step(projected, state, np.full(1, 340.0), np.full(1, 290.0))
        g = step(building, grid_state, np.full(1, 340.0), np.full(1, 290.0))
    assert np.all(np.isfinite(o["zone_temp_post"])) and o["electricity_cost_usd"][0] > 0
    assert np.abs(o["zone_temp_post"] - g["zone_temp_post"]).max() < 1.0


def test_the_projection_needs_the_direct_solve_with_interior_mass():
    plan = generate_sb1_plan(scale=0.15)
    sbsim = make_building(plan, SinusoidWeather(273.15, 283.15), physics="sbsim")
    with pytest.raises(ValueError, match="direct solve with interior mass"):
        project(sbsim.thermal)
    realistic = make_building(plan, SinusoidWeather(273.15, 283.15), physics="realistic")
    with pytest.raises(ValueError, match="unknown walls 'rooms'"):
        project(realistic.thermal, walls="rooms")


def test_a_saved_model_steps_to_the_same_bits_and_keeps_no_basis(building, tmp_path):
    """`save` keeps the reduced system: read back, the model steps as the one built, from a uniform start too;
    it cannot project a field (no basis) and says so; a file that is not a model is refused by name."""
    built = project(building.thermal, walls="pairs", meta={"walls": "pairs"})
    built.save(tmp_path / "m-projected.npz")
    loaded = ProjectedModel.load(tmp_path / "m-projected.npz")
    assert loaded.basis is None and loaded.meta == {"walls": "pairs"} and loaded.n == built.n
    np.testing.assert_array_equal(loaded.initial(291.0, 2), built.initial(291.0, 2))
    x, y = built.initial(291.0, 2), loaded.initial(291.0, 2)
    q, out = np.full((2, building.n_zones), 1500.0), np.array([275.0, 280.0])
    for _ in range(6):
        x, _, _ = built.advance(x, q, out)
        y, _, _ = loaded.advance(y, q, out)
    np.testing.assert_array_equal(x, y)
    with pytest.raises(ValueError, match="cannot project a grid field"):
        loaded.field_to_nodes(np.full(building.floorplan.shape, 290.0))
    copied = pickle.loads(pickle.dumps(loaded))  # a vector env's worker or a deep copy of the env
    x2, _, _ = copied.advance(loaded.initial(291.0, 2), q, out)
    x1, _, _ = loaded.advance(loaded.initial(291.0, 2), q, out)
    np.testing.assert_array_equal(x1, x2)
    (tmp_path / "bad.npz").write_bytes(b"not a zip")
    with pytest.raises(ValueError, match="bad.npz is not a projected zone model"):
        ProjectedModel.load(tmp_path / "bad.npz")


def test_a_building_steps_to_the_same_bits_alone_or_in_a_batch(building):
    """Each building's solve is its own (a batched SuperLU solve rounds differently from a single one)."""
    model = project(building.thermal, walls="pairs")
    rng = np.random.default_rng(0)
    x = model.initial(291.0, 5) + rng.normal(0.0, 0.5, (5, model.n))
    q, out = rng.uniform(0.0, 3000.0, (5, building.n_zones)), rng.uniform(270.0, 285.0, 5)
    batch, _, _ = model.advance(x, q, out)
    for b in range(5):
        alone, _, _ = model.advance(x[b : b + 1], q[b : b + 1], out[b : b + 1])
        np.testing.assert_array_equal(alone[0], batch[b])


def test_a_projected_model_of_another_plan_is_refused(building):
    model = project(building.thermal, walls="zones")
    other = generate_sb1_plan(scale=0.2)
    with pytest.raises(ValueError, match="projected zone model is of a"):
        make_building(other, SinusoidWeather(273.15, 283.15), physics="realistic", fidelity="zone", zone_params=model)


def test_the_zone_model_setting_names_what_it_takes():
    with pytest.raises(ScenarioError, match="unknown zone model 'exact'"):
        get_scenario("sb1-realistic-winter-days", zone_model="exact")
    for name in ("sb1-winter-days", "sb1-realistic-winter"):
        with pytest.raises(ScenarioError, match="projected zone model is of the realistic profile"):
            get_scenario(name, zone_model="projected")
    with pytest.raises(ScenarioError, match="zone_modes 2"):
        get_scenario("sb1-realistic-winter-days", zone_model="projected", zone_modes=2)
    days = get_scenario("sb1-realistic-winter-days", zone_model="projected")
    week = get_scenario("sb1-realistic-winter-week", zone_model="projected")
    assert days.network_name() == week.network_name() and days.network_name().endswith("-operational-projected")
    assert days.reset_states_name() == f"{days.reset_key()}-projected"


@pytest.mark.parametrize("climate", ["winter", "summer", "shoulder"])
def test_the_shipped_projected_model_reproduces_its_own_report(climate, tmp_path, monkeypatch):
    """The shipped model and reset states, read from the package, rerun a held-out date of the report that
    `sbdata fit-zone --projected` wrote when it built them (in memory, from the grid): the same costs."""
    monkeypatch.setenv("SBDATA_CACHE", str(tmp_path))  # the package's files only
    sc = get_scenario(f"sb1-realistic-{climate}-days", zone_model="projected")
    path = zone_params_path(sc)
    assert path is not None and path.parent == DATA_DIR / "zone"
    report = json.loads(path.with_name(path.stem + "-report.json").read_text())
    assert report["model"] == "projected" and report["nodes"] == ProjectedModel.load(path).n
    building = build_building(sc, fidelity="zone")
    date = sc.held_out_dates()[0]
    states = day_reset_fields(sc, building)
    run = closed_loop(building, sc.date_start_utc(date), states[sc.run_dates().index(date)], fit_policies(), 288)
    rows = [d for d in report["days"] if d["date"] == date]
    assert [d["policy"] for d in rows] == list(POLICY_NAMES)
    np.testing.assert_allclose(run["cost_usd"], [d["zone_cost_usd"] for d in rows], rtol=1e-9)


def test_fit_zone_projected_refuses_what_it_cannot_build(capsys):
    from sbdata.cli import main

    for argv, message in (
        (["sb1-realistic-winter-days", "--projected", "--modes", "2"], "--projected takes no --modes"),
        (["sb1-winter-days", "--projected"], "projected zone model is of the realistic profile"),
    ):
        with pytest.raises(SystemExit) as exit_:
            main(["fit-zone", *argv])
        assert exit_.value.code == 2 and message in capsys.readouterr().err


def test_the_week_runs_on_the_projected_model_through_gymnasium(tmp_path, monkeypatch):
    """A user's first line: `gym.make(..., zone_model="projected")`, reset from the stored state of its date."""
    import gymnasium as gym
    from gymnasium.utils.env_checker import check_env

    import sbdata  # noqa: F401 - registers the ids

    monkeypatch.setenv("SBDATA_CACHE", str(tmp_path))
    env = gym.make("sbdata/SB1RealisticWinterWeek-v0", zone_model="projected")
    check_env(env.unwrapped, skip_render_check=True)
    env.reset(seed=0)
    _, reward, *_ = env.step(np.zeros(2, np.float32))
    assert np.isfinite(reward)
