"""The grid's exact implicit step (`sbdata.sim.thermal.implicit`): energy, solvers, interior mass, sbsim's Jacobi."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import scipy.sparse as sp
from scipy.sparse.linalg import spsolve

from sbdata.sim.config import BuildingConfig, Material
from sbdata.sim.physics import Physics
from sbdata.sim.plan.floorplan import preprocess_plan
from sbdata.sim.plan.plan_generator import generate_sb1_plan
from sbdata.sim.thermal import radiation
from sbdata.sim.thermal.grid import build_thermal_grid, jacobi_solve_reference
from sbdata.sim.thermal.implicit import build_implicit_grid, heat_balance, implicit_step, iterative_step

# Realistic materials: light air (rho c once), gypsum partitions, an insulated envelope; mass as a floor slab.
CONFIG = BuildingConfig(
    cell_size_m=0.2,
    convection_coefficient=20.0,
    air=Material(50.0, 1.2, 1006.0),
    interior_wall=Material(0.5, 800.0, 1090.0),
    exterior_wall=Material(0.05, 1000.0, 1000.0),
)
MASS = Material(10.0, 100.0, 700.0)


@pytest.fixture(scope="module")
def plan():
    return preprocess_plan(generate_sb1_plan(scale=0.3, cell_size_m=0.2), 0.2, 5, 2, True)


def _state(fp, grid, batch=2, seed=0):
    rng = np.random.default_rng(seed)
    temp = 290.0 + 6.0 * rng.random((batch, *fp.shape))
    mass = 288.0 + 4.0 * rng.random((batch, grid.n))
    q = np.zeros((batch, *fp.shape))
    cells = np.flatnonzero(fp.diffuser_weight.ravel() > 0)
    q.reshape(batch, -1)[:, cells] = 400.0 * rng.random((batch, len(cells)))
    return temp, mass, q, np.array([271.0, 283.0][:batch])


def test_energy_is_conserved_to_rounding_in_the_series_model(plan):
    grid = build_implicit_grid(plan, CONFIG, MASS)
    temp, mass, q, t_inf = _state(plan, grid)
    new, new_mass = implicit_step(grid, temp, mass, q, t_inf)
    balance = heat_balance(grid, (temp, mass), (new, new_mass), q, t_inf)
    scale = np.abs(balance["stored_air"]) + np.abs(balance["stored_mass"]) + np.abs(balance["lost"]) + balance["input"]
    assert np.all(balance["made"] == 0.0)
    assert np.all(np.abs(balance["residual"]) <= 1e-9 * scale), balance
    assert np.all(np.abs(balance["stored_mass"]) > 0) and np.all(balance["lost"] > 0)
    # exterior CVs take the outdoor temperature; a CV without mass keeps its mass value untouched
    assert np.all(new[0][plan.exterior] == t_inf[0])
    walls = grid.mass_storage == 0
    assert np.array_equal(new_mass[:, walls], mass[:, walls])


def test_sbsims_own_faces_make_heat_between_materials(plan):
    """The "owner" faces (each CV's own k over its own extent, sbsim's TF solver) disagree at every face between
    air and a wall: heat appears there, which the series faces never make."""
    grid = build_implicit_grid(plan, CONFIG, MASS, faces="owner")
    temp, mass, q, t_inf = _state(plan, grid)
    new, new_mass = implicit_step(grid, temp, mass, q, t_inf)
    balance = heat_balance(grid, (temp, mass), (new, new_mass), q, t_inf)
    scale = np.abs(balance["stored_air"]) + np.abs(balance["lost"]) + balance["input"]
    assert np.all(np.abs(balance["made"]) > 1e-6 * scale)
    assert np.all(np.abs(balance["residual"]) <= 1e-9 * scale)  # the ledger still closes with "made" in it


def test_the_direct_solve_equals_the_iterative_solve_run_to_1e_5_k(plan):
    grid = build_implicit_grid(plan, CONFIG, MASS)
    temp, mass, q, t_inf = _state(plan, grid)
    direct, direct_mass = implicit_step(grid, temp, mass, q, t_inf)
    iterated, iterated_mass, iterations = iterative_step(grid, temp, mass, q, t_inf, tolerance_k=1e-5)
    assert np.all(iterations > 10)
    assert np.max(np.abs(direct - iterated)) <= 1e-5
    assert np.max(np.abs(direct_mass - iterated_mass)) <= 1e-5
    tight = iterative_step(grid, temp, mass, q, t_inf, tolerance_k=1e-10)[0]
    assert np.max(np.abs(direct - tight)) <= 1e-8


def test_the_eliminated_mass_node_equals_the_coupled_system(plan):
    """Solving air and mass nodes together (N + M unknowns) gives what the elimination gives."""
    grid = build_implicit_grid(plan, CONFIG, MASS)
    temp, mass, q, t_inf = _state(plan, grid, batch=1)
    new, new_mass = implicit_step(grid, temp, mass, q, t_inf)
    n = grid.n
    has = np.flatnonzero(grid.mass_storage > 0)
    m = len(has)
    k, s = grid.mass_coupling[has], grid.mass_storage[has]
    air_only = grid.matrix - sp.diags(grid.mass_weight())
    coupled = sp.bmat(
        [
            [air_only + sp.csr_matrix((k, (has, has)), shape=(n, n)), sp.csr_matrix((-k, (has, np.arange(m))), (n, m))],
            [sp.csr_matrix((-k, (np.arange(m), has)), (m, n)), sp.diags(k + s)],
        ],
        format="csc",
    )
    t0 = temp.reshape(1, -1)[0, grid.unknowns]
    qq = q.reshape(1, -1)[0, grid.unknowns]
    rhs = np.concatenate([grid.storage * t0 + qq + grid.ambient * t_inf[0], s * mass[0, has]])
    x = spsolve(coupled, rhs)
    assert np.max(np.abs(x[:n] - new.reshape(1, -1)[0, grid.unknowns])) < 1e-9
    assert np.max(np.abs(x[n:] - new_mass[0, has])) < 1e-9


def test_the_mass_node_is_sbsims_picard_iteration_converged(plan):
    """Upstream sbsim solves air with the mass temperature of the last iteration, then updates every mass node
    from the step's start, T_m = (T_air + t0 T_m^-) / (1 + t0) with t0 = rho_m c_m z^2 / (k_m dt), until the
    largest change is below its threshold; converged, it is the exact coupled step."""
    mass_material = Material(0.5, 2000.0, 1000.0)  # upstream's test values: k 0.5, c 1000, rho 2000
    grid = build_implicit_grid(plan, CONFIG, mass_material)
    temp, mass, q, t_inf = _state(plan, grid, batch=1)
    new, new_mass = implicit_step(grid, temp, mass, q, t_inf)
    t0m = (
        mass_material.density
        * mass_material.heat_capacity
        * CONFIG.floor_height_m**2
        / (mass_material.conductivity * CONFIG.time_step_s)
    )
    assert t0m == pytest.approx(120_000.0)
    has = grid.mass_storage > 0
    assert np.allclose(grid.mass_storage[has] / grid.mass_coupling[has], t0m)
    air_only = (grid.matrix - sp.diags(grid.mass_weight()) + sp.diags(grid.mass_coupling)).tocsc()
    t0 = temp.reshape(1, -1)[0, grid.unknowns]
    qq = q.reshape(1, -1)[0, grid.unknowns]
    guess = mass[0].copy()
    for _ in range(100):
        air = spsolve(air_only, grid.storage * t0 + qq + grid.ambient * t_inf[0] + grid.mass_coupling * guess)
        updated = np.where(has, (air + t0m * mass[0]) / (1 + t0m), mass[0])
        change, guess = np.max(np.abs(updated - guess)), updated
        if change < 1e-12:
            break
    assert np.max(np.abs(air - new.reshape(1, -1)[0, grid.unknowns])) < 1e-8
    assert np.max(np.abs(guess - new_mass[0])) < 1e-8


def test_the_owner_model_is_sbsims_jacobi_operator(plan):
    """With sbsim's own faces and one c_p, the direct step is the fixed point of sbsim's Jacobi solve."""
    physics = Physics.sbsim().replace(cp_squared_capacity=False, mirrored_horizontal_neighbours=False)
    heavy = dataclasses.replace(CONFIG, air=Material(50.0, 400.0, 1006.0))  # Jacobi converges in float32 here
    grid = build_implicit_grid(plan, heavy, None, faces="owner")
    temp, mass, q, t_inf = _state(plan, grid, batch=1)
    direct = implicit_step(grid, temp, mass, q, t_inf)[0]
    jacobi, iterations, last = jacobi_solve_reference(
        build_thermal_grid(plan, heavy, physics), temp.astype(np.float32), q.astype(np.float32), t_inf, 1e-4, 50_000
    )
    assert last[0] <= 1e-4 and iterations[0] > 10
    assert np.max(np.abs(direct - jacobi)) < 2e-3  # float32 Jacobi at 1e-4 K increments


def test_the_factor_is_reused_across_steps_and_buildings(plan):
    grid = build_implicit_grid(plan, CONFIG, MASS)
    temp, mass, q, t_inf = _state(plan, grid, batch=2)
    together = implicit_step(grid, temp, mass, q, t_inf)
    for b in range(2):
        alone = implicit_step(grid, temp[b : b + 1], mass[b : b + 1], q[b : b + 1], t_inf[b : b + 1])
        assert np.allclose(alone[0][0], together[0][b], rtol=0, atol=1e-10)
    # a steady state stays put: no heat in, everything at the outdoor temperature
    still = np.full_like(temp, 280.0)
    out = implicit_step(grid, still, np.full_like(mass, 280.0), np.zeros_like(q), np.array([280.0, 280.0]))
    assert np.allclose(out[0], 280.0, atol=1e-9) and np.allclose(out[1], 280.0, atol=1e-9)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"faces": "mirrored"}, "unknown face model 'mirrored'"),
        ({"mass": Material(0.0, 2000.0, 1000.0)}, "interior mass needs a positive conductivity"),
    ],
)
def test_bad_settings_are_named(plan, kwargs, message):
    with pytest.raises(ValueError, match=message):
        build_implicit_grid(plan, CONFIG, **kwargs)


# ------------------------------------------------------------------------------- interior longwave radiation

# Upstream sbsim's building_radiation_utils_test.py: three surfaces, emissivities and view factors, its A~^-1 and
# IFA_inv, and the net flux leaving each at 1200, 500 and 1102 K.
UPSTREAM_EPS = np.array([0.8, 0.4, 0.8])
UPSTREAM_F = np.array([[0.0, 0.5, 0.5], [0.5, 0.0, 0.5], [0.5, 0.5, 0.0]])


def test_the_exchange_matrix_is_upstreams_on_its_test_case():
    a_inv = radiation.a_tilde_inverse(UPSTREAM_EPS, UPSTREAM_F)
    np.testing.assert_allclose(a_inv, [[0.83982684, 0.04761905, 0.11255411], [0.28571429, 0.42857143, 0.28571429],
                                       [0.11255411, 0.04761905, 0.83982684]], atol=1e-8)  # fmt: skip
    ifa = radiation.exchange_matrix(UPSTREAM_EPS, UPSTREAM_F)
    np.testing.assert_allclose(ifa, [[0.64069264, -0.19047619, -0.45021645], [-0.19047619, 0.38095238, -0.19047619],
                                     [-0.45021645, -0.19047619, 0.64069264]], atol=1e-8)  # fmt: skip
    q = radiation.net_flux_leaving(np.array([1200.0, 500.0, 1102.0]), ifa)
    np.testing.assert_allclose(q, [3.70061961e4, -3.69724724e4, -3.37237040e1], rtol=1e-8)
    assert np.allclose(ifa.sum(axis=1), 0.0, atol=1e-12)  # a closed enclosure: nothing at a uniform temperature


def test_the_rooms_star_is_upstreams_radiosity_under_uniform_view_factors_and_linearises_it():
    """With F_ij = A_j / sum(A) upstream's exchange matrix is exactly the star through the room's node; about the
    mean temperature the star's conductances 4 sigma T_m^3 eps A give upstream's T^4 exchange to 1% of its largest."""
    rng = np.random.default_rng(4)
    area = 0.6 * rng.integers(1, 3, 12)
    eps = rng.uniform(0.5, 0.95, 12)
    f = np.broadcast_to(area / area.sum(), (12, 12))
    temps = 294.0 + rng.uniform(-1.5, 1.5, 12)
    exact = radiation.net_flux_leaving(temps, radiation.exchange_matrix(eps, f))
    np.testing.assert_allclose(radiation.star_flux_leaving(temps, eps, area), exact, rtol=1e-9, atol=1e-9)
    g = radiation.radiative_coefficient(294.0) * eps * area
    node = (g @ temps) / g.sum()
    gain = g * (node - temps)  # W into each surface, the linearised star
    assert np.max(np.abs(gain + area * exact)) <= 0.01 * np.max(np.abs(area * exact))  # within 1.5 K of T_m
    assert abs(gain.sum()) < 1e-12 * np.abs(gain).sum() and radiation.radiative_coefficient(294.0) == pytest.approx(
        5.763, abs=1e-3)  # fmt: skip


def test_interior_radiation_conserves_energy_and_is_the_eliminated_exchange(plan):
    """The radiant nodes are in the matrix: the step still closes the energy ledger to rounding, equals the system
    in which each room's nodes are eliminated (every pair of its walls coupled by G_i G_j / sum(G)), and leaves a
    uniform building at the outdoor temperature as it is."""
    grid = build_implicit_grid(plan, CONFIG, MASS, radiation=True)
    plain = build_implicit_grid(plan, CONFIG, MASS)
    assert grid.n_radiant == plan.n_zones and grid.matrix.shape == (grid.n + grid.n_radiant,) * 2
    assert abs(grid.matrix - grid.matrix.T).max() == 0.0
    temp, mass, q, t_inf = _state(plan, grid)
    new, new_mass = implicit_step(grid, temp, mass, q, t_inf)
    balance = heat_balance(grid, (temp, mass), (new, new_mass), q, t_inf)
    scale = np.abs(balance["stored_air"]) + np.abs(balance["stored_mass"]) + np.abs(balance["lost"]) + balance["input"]
    assert np.all(np.abs(balance["residual"]) <= 1e-9 * scale), balance
    without = implicit_step(plain, temp, mass, q, t_inf)[0]
    assert np.max(np.abs(new - without)[:, plan.interior_wall]) > 1e-3  # radiation moves heat between the walls
    # the rooms' nodes eliminated: a dense coupling of each room's walls, solved directly
    n, r = grid.n, grid.n_radiant
    a = grid.matrix.tocsr()
    eliminated = (a[:n, :n] - a[:n, n:] @ sp.diags(1.0 / a.diagonal()[n:]) @ a[n:, :n]).tocsc()
    rhs = (grid.storage * temp[0].ravel()[grid.unknowns] + q[0].ravel()[grid.unknowns] + grid.ambient * t_inf[0]
           + grid.mass_weight() * mass[0])  # fmt: skip
    np.testing.assert_allclose(spsolve(eliminated, rhs), new[0].ravel()[grid.unknowns], rtol=0, atol=1e-9)
    assert r == len(np.unique(grid.radiant_node)) and np.all(grid.radiant_g > 0)
    still = implicit_step(grid, np.full_like(temp, 285.0), np.full_like(mass, 285.0), np.zeros_like(q),
                          np.array([285.0, 285.0]))  # fmt: skip
    assert np.allclose(still[0], 285.0, atol=1e-9)


def test_radiant_surfaces_of_two_rooms_exactly():
    """Two 7 x 3 rooms, a one-CV partition between them: the envelope is two CVs thick (the plan's shell thickened,
    its ends on the partition included), so each room's surfaces are the partition's 3 CVs between, one
    0.2 m x 3 m face each; the envelope takes no part (as upstream's interior walls)."""
    from sbdata.sim.plan.floorplan import preprocess_plan as prep

    rooms = np.full((13, 13), 2, np.int8)
    rooms[2:11, 2:11] = 1
    rooms[3:10, 3:6] = 0
    rooms[3:10, 7:10] = 0
    fp = prep(rooms, 0.2, 5, 2, True)
    s = radiation.radiant_surfaces(fp, CONFIG)
    assert s.n_nodes == 2 and len(s.cell) == 6 and np.all(s.area_m2 == pytest.approx(0.6))
    assert np.all(fp.interior_wall.ravel()[s.cell]) and np.array_equal(np.bincount(s.node), [3, 3])
    assert set(s.cell[s.node == 0]) == set(s.cell[s.node == 1])  # the partition faces both rooms
    assert s.conductance == pytest.approx(radiation.radiative_coefficient(294.0) * 0.8 * 0.6)


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"interior_wall_emissivity": 0.0}, r"interior_wall_emissivity must be in \(0, 1\], got 0.0"),
        ({"interior_wall_emissivity": 1.5}, r"interior_wall_emissivity must be in \(0, 1\], got 1.5"),
        ({"radiation_mean_k": -3.0}, "radiation_mean_k must be a positive temperature"),
    ],
)
def test_bad_radiation_settings_are_named(plan, change, message):
    with pytest.raises(ValueError, match=message):
        build_implicit_grid(plan, dataclasses.replace(CONFIG, **change), radiation=True)
    with pytest.raises(ValueError, match="the iterative solve's error bound"):
        grid = build_implicit_grid(plan, CONFIG, radiation=True)
        iterative_step(grid, *_state(plan, grid))
