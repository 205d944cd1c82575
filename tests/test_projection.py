"""The grid's direct solve projected onto nodes and modes (`sbdata.sim.thermal.projection`)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import scipy.sparse as sp

from sbdata.fit_zone import fit_policies
from sbdata.sim.inputs.clock import parse_time
from sbdata.sim.inputs.weather import SinusoidWeather
from sbdata.sim.physics import Physics
from sbdata.sim.plan.plan_generator import generate_sb1_plan
from sbdata.sim.profiles import REALISTIC_BUILDING
from sbdata.sim.simulator import make_building, reset, step
from sbdata.sim.thermal.projection import coupled_system, project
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
