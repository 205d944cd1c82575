"""The zone fidelity: node map, fitted network invariants, save/load, and closeness to the grid (tiny plan)."""

from __future__ import annotations

import numpy as np
import pytest

from sbdata.fit_zone import EXCITATION_SPREADS_K, closed_loop, excitation_policies, fit_policies
from sbdata.scenarios import build, get_scenario
from sbdata.sim.inputs.weather import SinusoidWeather
from sbdata.sim.plan.plan_generator import generate_sb1_plan
from sbdata.sim.simulator import make_building
from sbdata.sim.thermal.zone_model import CENTRE_LAYER, MODE_LAYER, SHELL_LAYER, ZoneModel, ZoneParams, cell_nodes
from sbdata.sim.zone_fit import Trajectory, fit, node_residuals, record, residual_modes

from .conftest import TINY

STEPS = 120


@pytest.fixture(scope="module")
def fitted():
    sc = get_scenario("sb1-summer", **TINY)
    grid = build(sc, fidelity="grid")
    start = sc.start_utc + 4 * 3600  # 04:00: the comfort window opens within the recording
    data = record(grid, start, 294.0, fit_policies(), STEPS)
    return sc, grid, start, data, fit(grid, data)


def test_every_air_cell_is_in_one_node_of_its_zone():
    fp = make_building(generate_sb1_plan(scale=0.15), SinusoidWeather(288.0, 293.0)).floorplan
    nodes, zl = cell_nodes(fp)
    air = fp.zone_id.ravel() >= 0
    assert (nodes[air] >= 0).all()
    assert np.array_equal(zl[nodes[air], 0], fp.zone_id.ravel()[air])
    assert set(np.unique(zl[:, 1])) <= {0, 1, 2, 3, SHELL_LAYER}
    # wall nodes hold exterior-wall cells only
    wall_cells = nodes >= 0
    wall_cells &= zl[np.maximum(nodes, 0), 1] >= 3
    assert fp.exterior_wall.ravel()[wall_cells].all()


def test_fitted_network_is_stable_and_keeps_equilibrium(fitted):
    sc, grid, _, _, params = fitted
    a = params.a.toarray()
    assert (a >= -1e-12).all(), "couplings are non-negative"
    assert np.abs(np.linalg.eigvals(a)).max() <= 1.0 + 1e-9
    # A building at one uniform temperature equal to the outside, with no heat, stays there.
    model = ZoneModel.from_params(params, grid.floorplan)
    x = model.initial(290.0, 2)
    new, _, _ = model.advance(x, np.zeros((2, grid.n_zones)), np.full(2, 290.0))
    np.testing.assert_allclose(new, 290.0, atol=1e-9)
    # Heat warms, and only the heated zone's nodes directly.
    q = np.zeros((1, grid.n_zones))
    q[0, 5] = 1000.0
    warm, _, _ = model.advance(model.initial(290.0, 1), q, np.full(1, 290.0))
    assert (warm >= 290.0 - 1e-9).all() and warm[0, params.node_zone == 5].max() > 290.0
    assert np.allclose(warm[0, params.node_zone != 5], 290.0)


def test_field_maps_onto_nodes_as_cell_means(fitted):
    _, grid, _, _, params = fitted
    model = ZoneModel.from_params(params, grid.floorplan)
    rng = np.random.default_rng(0)
    field = rng.uniform(285.0, 300.0, grid.floorplan.shape)
    nodes = model.field_to_nodes(field)[0]
    for p in (0, len(nodes) // 2, len(nodes) - 1):
        np.testing.assert_allclose(nodes[p], field.ravel()[model.cell_node == p].mean())
    # a zone's mean is the cell-weighted mean of its air nodes, as the grid computes it
    np.testing.assert_allclose(
        model.zone_means(model.initial(field, 1))[0], grid.thermal.zone_means(field[None])[0], atol=1e-4
    )


def test_save_load_round_trip(fitted, tmp_path):
    _, grid, _, _, params = fitted
    params.save(tmp_path / "p.npz")
    again = ZoneParams.load(tmp_path / "p.npz")
    m1, m2 = ZoneModel.from_params(params, grid.floorplan), ZoneModel.from_params(again, grid.floorplan)
    x = m1.initial(294.0, 3)
    q = np.random.default_rng(1).uniform(-50, 2000, (3, grid.n_zones))
    np.testing.assert_array_equal(m1.advance(x, q, np.full(3, 289.0))[0], m2.advance(x, q, np.full(3, 289.0))[0])
    assert again.meta == params.meta


def test_params_for_another_plan_are_refused(fitted):
    _, _, _, _, params = fitted
    other = make_building(generate_sb1_plan(scale=0.2), SinusoidWeather(288.0, 293.0)).floorplan
    with pytest.raises(ValueError, match="do not fit this floor plan"):
        ZoneModel.from_params(params, other)


def test_zone_fidelity_tracks_the_grid(fitted):
    """Closed loop over the recorded window: zone temperatures and costs stay near the grid's.

    A smoke test on a tiny plan fitted to 10 hours: it catches a broken or unstable network, not the
    fidelity targets, which are measured at full size by `sbdata fit-zone` (docs/validation.md).
    On this plan strong heating (max-action) is where the network is least accurate.
    """
    sc, _, start, data, params = fitted
    zone = make_building(sc.plan(), sc.weather(), fidelity="zone", zone_params=params)
    run = closed_loop(zone, start, 294.0, fit_policies(), STEPS)
    rmse = np.sqrt(((run["zone_temp"] - data.zone_post) ** 2).mean(axis=(0, 2)))
    assert (rmse < 1.0).all(), rmse
    np.testing.assert_allclose(run["cost_usd"], data.cost_usd.sum(axis=0), rtol=0.5)


def test_fit_rejects_a_horizon_longer_than_the_data(fitted):
    _, grid, _, data, _ = fitted
    with pytest.raises(ValueError, match="horizon must be in"):
        fit(grid, data, horizon=1000)


def test_centre_nodes_split_large_cores_only(fitted, tmp_path):
    """centre_cells adds a node for the air deep inside a zone's core; 0 leaves the layout as it was."""
    _, grid, start, _, params = fitted
    fp = grid.floorplan
    plain, zl_plain = cell_nodes(fp)
    assert np.array_equal(zl_plain[:, 0], params.node_zone) and np.array_equal(zl_plain[:, 1], params.node_layer)
    nodes, zl = cell_nodes(fp, centre_cells=2)
    assert (zl[:, 1] == CENTRE_LAYER).any() and len(zl) > len(zl_plain)
    air = fp.zone_id.ravel() >= 0
    assert np.array_equal(zl[nodes[air], 0], fp.zone_id.ravel()[air])  # still one zone per node
    # A centre cell lies more than centre_cells from every cell of another zone or wall.
    centre = np.flatnonzero((nodes >= 0) & (zl[np.maximum(nodes, 0), 1] == CENTRE_LAYER))
    rows, cols = np.unravel_index(centre, fp.shape)
    zone = fp.zone_id
    for r, c in list(zip(rows, cols, strict=True))[:: max(1, len(rows) // 50)]:
        assert (zone[r - 2 : r + 3, c - 2 : c + 3] == zone[r, c]).all()
    # Fitted and stepped with that layout; saved and loaded with it; trajectories of another layout refused.
    data = record(grid, start, 294.0, fit_policies()[:2], 24, centre_cells=2)
    with pytest.raises(ValueError, match="record them with the same layout"):
        fit(grid, data)
    split = fit(grid, data, centre_cells=2)
    model = ZoneModel.from_params(split, fp)
    new, _, _ = model.advance(model.initial(290.0, 1), np.zeros((1, grid.n_zones)), np.full(1, 290.0))
    np.testing.assert_allclose(new, 290.0, atol=1e-9)
    split.save(tmp_path / "split.npz")
    assert ZoneParams.load(tmp_path / "split.npz").centre_cells == 2
    assert ZoneModel.from_params(ZoneParams.load(tmp_path / "split.npz"), fp).params.n_nodes == len(zl)


@pytest.fixture(scope="module")
def with_modes(fitted):
    """A network whose state carries 2 modes per zone, from snapshots of a short recording."""
    _, grid, start, _, _ = fitted
    cell_node, zl = cell_nodes(grid.floorplan)
    snaps = []

    def keep(k: int, fields: np.ndarray) -> None:
        snaps.append(node_residuals(cell_node, len(zl), fields))

    record(grid, start, 294.0, fit_policies(), 24, snapshot=keep)
    modes = residual_modes(cell_node, zl[:, 0], np.concatenate(snaps), 2)
    data = record(grid, start, 294.0, fit_policies(), 24, modes=modes)
    return modes, data, fit(grid, data, modes=modes)


def test_modes_are_orthonormal_patterns_within_nodes(fitted, with_modes):
    _, grid, _, _, params = fitted
    modes, _, _ = with_modes
    np.testing.assert_allclose((modes @ modes.T).toarray(), np.eye(modes.shape[0]), atol=1e-9)
    cell_node, zl = cell_nodes(grid.floorplan)
    assert modes.shape == (2 * grid.n_zones, cell_node.size)
    # Every mode lies in its own zone's cells and has zero mean over each of its nodes.
    for i in range(0, modes.shape[0], 7):
        row = modes.getrow(i)
        nodes = cell_node[row.indices]
        assert (zl[nodes, 0] == i // 2).all()
        sums = np.bincount(nodes, weights=row.data, minlength=len(zl))
        np.testing.assert_allclose(sums, 0.0, atol=1e-9)


def test_a_network_with_modes_is_stable(fitted, with_modes):
    """Zones whose modes would make the network unstable are refitted without them, and named."""
    _, grid, _, _, plain = fitted
    _, data, params = with_modes
    dropped = params.meta["zones_without_modes"]
    assert 0 < len(dropped) < params.bq.shape[1], "two hours of data pin some zones' modes down, not all"
    assert np.abs(np.linalg.eigvals(params.a.toarray())).max() <= 1.0 + 1e-9
    a = params.a.tocsr()
    for zone in range(params.bq.shape[1]):
        nodes = np.flatnonzero((params.node_zone == zone) & (params.node_layer != MODE_LAYER))
        modes = np.flatnonzero((params.node_zone == zone) & (params.node_layer == MODE_LAYER))
        reads_modes = a[nodes][:, modes].nnz > 0
        assert reads_modes == (zone not in dropped)
        if zone in dropped:
            assert a[modes].nnz == 0, "a dropped zone's modes decay at once"
    # A dropped zone's nodes are fitted as without modes, row for row.
    n = plain.n_nodes
    rest = {f: getattr(data, f) for f in Trajectory.fields()[2:]}
    without = fit(grid, Trajectory(nodes_pre=data.nodes_pre[..., :n], nodes_post=data.nodes_post[..., :n], **rest))
    nodes = np.flatnonzero((params.node_zone == dropped[0]) & (params.node_layer != MODE_LAYER))
    np.testing.assert_array_equal(params.a[nodes][:, :n].toarray(), without.a[nodes].toarray())


def test_a_state_with_modes_maps_fields_steps_and_round_trips(fitted, with_modes, tmp_path):
    _, grid, _, _, plain = fitted
    modes, _, params = with_modes
    assert params.n_modes == modes.shape[0] and params.n_nodes == plain.n_nodes + params.n_modes
    model = ZoneModel.from_params(params, grid.floorplan)
    field = np.random.default_rng(0).uniform(285.0, 300.0, grid.floorplan.shape)
    state = model.field_to_nodes(field)[0]
    np.testing.assert_allclose(
        state[: plain.n_nodes], ZoneModel.from_params(plain, grid.floorplan).field_to_nodes(field)[0]
    )
    np.testing.assert_allclose(state[plain.n_nodes :], modes @ field.ravel())
    # A uniform field has no pattern; at the outdoor temperature with no heat it stays as it is.
    x = model.initial(290.0, 2)
    assert (x[:, plain.n_nodes :] == 0).all()
    new, _, _ = model.advance(x, np.zeros((2, grid.n_zones)), np.full(2, 290.0))
    np.testing.assert_allclose(new[:, : plain.n_nodes], 290.0, atol=1e-9)
    np.testing.assert_allclose(new[:, plain.n_nodes :], 0.0, atol=1e-9)
    # Modes are not air: zone means read the nodes only.
    np.testing.assert_allclose(
        model.zone_means(model.initial(field, 1)), grid.thermal.zone_means(field[None]), atol=1e-4
    )
    params.save(tmp_path / "m.npz")
    again = ZoneModel.from_params(ZoneParams.load(tmp_path / "m.npz"), grid.floorplan)
    np.testing.assert_array_equal(again.field_to_nodes(field), model.field_to_nodes(field))
    q = np.random.default_rng(1).uniform(0, 2000, (1, grid.n_zones))
    x = model.initial(field, 1)
    np.testing.assert_array_equal(model.advance(x, q, np.full(1, 289.0))[0], again.advance(x, q, np.full(1, 289.0))[0])


def test_fit_refuses_trajectories_recorded_without_the_modes(fitted, with_modes):
    _, grid, _, plain_data, _ = fitted
    modes, _, _ = with_modes
    with pytest.raises(ValueError, match="record them with the same layout"):
        fit(grid, plain_data, modes=modes)


def test_thermostat_offsets_make_a_zone_heat_on_its_own_and_zero_offsets_change_nothing():
    """`record` policies with a third entry bias their thermostats' sensors: neighbours heat independently."""
    sc = get_scenario("sb1-summer", **TINY)
    grid = build(sc, fidelity="grid")
    start = sc.start_utc + 4 * 3600
    z = grid.n_zones
    plain = fit_policies()[0]
    colder = np.zeros(z)
    colder[5] = -3.0  # zone 5's thermostat reads 3 K low: it asks for heat its neighbours do not

    def zero(t, k):
        return (*plain(t, k), np.zeros(z))

    def biased(t, k):
        return (*plain(t, k), colder)

    base = record(grid, start, 294.0, [plain, plain], 24)
    same = record(grid, start, 294.0, [plain, zero], 24)
    other = record(grid, start, 294.0, [plain, biased], 24)
    for f in Trajectory.fields():
        np.testing.assert_array_equal(getattr(base, f), getattr(same, f))
    heat = other.heat_w[:, 1] - other.heat_w[:, 0]
    assert heat[:, 5].sum() > 0.0  # the biased zone got more heat
    assert np.abs(heat[:, np.arange(z) != 5]).max() < np.abs(heat[:, 5]).max()
    assert other.zone_post[-1, 1, 5] > other.zone_post[-1, 0, 5]  # and is warmer for it


def test_excitation_policies_offset_every_zone_within_their_spread_hour_by_hour():
    z = 126
    policies = excitation_policies(z)
    assert len(policies) == len(EXCITATION_SPREADS_K)
    t = np.zeros(1)
    for policy, spread in zip(policies, EXCITATION_SPREADS_K, strict=True):
        water, air, off = policy(t, 0)
        assert water.shape == air.shape == (1,) and off.shape == (z,)
        assert 310.0 <= water[0] <= 355.0 and 285.0 <= air[0] <= 300.0
        assert np.abs(off).max() <= spread and off.std() > spread / 3
        np.testing.assert_array_equal(policy(t, 11)[2], off)  # held for the hour
        assert not np.array_equal(policy(t, 12)[2], off)
    again = excitation_policies(z)
    np.testing.assert_array_equal(again[1](t, 40)[2], policies[1](t, 40)[2])


def test_a_zone_network_of_the_realistic_building_carries_its_interior_mass():
    """With interior mass the state has one mass node per air node, coupled to that air node only; fitted on a
    recorded day (VAV heat and gains as the heat in), the network follows the grid in closed loop."""
    from sbdata.sim.inputs.clock import parse_time
    from sbdata.sim.profiles import REALISTIC_BUILDING
    from sbdata.sim.thermal.zone_model import MASS_LAYER, air_nodes
    from sbdata.sim.zone_fit import has_mass

    plan = generate_sb1_plan(scale=0.3, cell_size_m=REALISTIC_BUILDING.cell_size_m)
    weather = SinusoidWeather(273.15, 283.15)
    grid = make_building(plan, weather, physics="realistic")
    assert has_mass(grid) and not has_mass(make_building(plan, weather, physics="sbsim"))
    start = parse_time("2023-01-12T00:00", "US/Pacific")
    data = record(grid, start, 294.0, fit_policies(), 288)
    _, zl = cell_nodes(grid.floorplan)
    assert data.nodes_pre.shape[-1] == len(zl) + len(air_nodes(zl[:, 1]))
    assert np.any(data.heat_w[:, 0] != 0.0)
    params = fit(grid, data)
    mass = np.flatnonzero(params.node_layer == MASS_LAYER)
    assert params.n_mass == len(mass) == len(air_nodes(zl[:, 1])) and np.all(params.node_weight[mass] == 0)
    a = params.a.tocsr()
    for m, air in zip(mass, air_nodes(zl[:, 1]), strict=True):  # each mass node reads its own air node only
        assert set(a[m].indices) <= {m, air} and not params.bq[m].toarray().any()
    model = ZoneModel.from_params(params, grid.floorplan)
    field = np.full(grid.floorplan.shape, 294.0)
    assert np.allclose(model.field_to_nodes(field), 294.0)  # mass at its air's temperature
    zone = make_building(plan, weather, physics="realistic", fidelity="zone", zone_params=params)
    run = closed_loop(zone, start, 294.0, fit_policies(), 288)
    err = run["zone_temp"] - data.zone_post
    assert np.sqrt((err**2).mean()) < 0.3
    assert np.all(np.abs(run["cost_usd"] / data.cost_usd.sum(axis=0) - 1.0) < 0.1)


def test_modes_ride_beside_the_interior_mass_nodes():
    """A realistic building's state carries its cell nodes, then its mass nodes, then its modes: the mass nodes
    read their air node only (no modes), the network is stable, and a field maps onto that state."""
    from sbdata.sim.inputs.clock import parse_time
    from sbdata.sim.profiles import REALISTIC_BUILDING
    from sbdata.sim.thermal.zone_model import MASS_LAYER, air_nodes

    plan = generate_sb1_plan(scale=0.3, cell_size_m=REALISTIC_BUILDING.cell_size_m)
    grid = make_building(plan, SinusoidWeather(273.15, 283.15), physics="realistic")
    start = parse_time("2023-01-12T06:00", "US/Pacific")
    cell_node, zl = cell_nodes(grid.floorplan)
    snaps = []
    record(
        grid,
        start,
        294.0,
        fit_policies(),
        48,
        snapshot=lambda k, f: snaps.append(node_residuals(cell_node, len(zl), f)),
    )
    modes = residual_modes(cell_node, zl[:, 0], np.concatenate(snaps), 2)
    data = record(grid, start, 294.0, fit_policies(), 24, modes=modes)
    n_mass = len(air_nodes(zl[:, 1]))
    assert data.nodes_pre.shape[-1] == len(zl) + n_mass + modes.shape[0]
    params = fit(grid, data, modes=modes)
    assert params.n_mass == n_mass and params.n_modes == modes.shape[0]
    mass = np.flatnonzero(params.node_layer == MASS_LAYER)
    np.testing.assert_array_equal(mass, len(zl) + np.arange(n_mass))
    a = params.a.tocsr()
    assert a[mass][:, np.flatnonzero(params.node_layer == MODE_LAYER)].nnz == 0, "a mass node reads no modes"
    assert np.abs(np.linalg.eigvals(a.toarray())).max() <= 1.0 + 1e-9
    model = ZoneModel.from_params(params, grid.floorplan)
    field = np.full(grid.floorplan.shape, 294.0)
    state = model.field_to_nodes(field)[0]
    np.testing.assert_allclose(state[: len(zl) + n_mass], 294.0)
    np.testing.assert_allclose(state[len(zl) + n_mass :], 0.0, atol=1e-9)  # a uniform field has no pattern
