"""The grid's exact implicit step: the backward-Euler heat balance solved directly, with interior mass.

sbsim's TF solver iterates Jacobi sweeps until the largest increment is 0.1 K, so one sweep behaves like an
explicit step with an inflated capacity (`sbdata.sim.thermal.grid`). Here the same backward-Euler balance of
every control volume (CV) that is not exterior space,

    C_P/dt (T_P - T_P^-) = sum_N G_PN (T_N - T_P) + G_P,inf (T_inf - T_P) + K_P (T_m,P - T_P) + Q_P,

is one sparse linear system `A T = b` whose matrix does not change while the building runs: it is factored
once (`scipy.sparse.linalg.splu`, a fill-reducing minimum-degree ordering on A + A^T) and every step of every
building in the batch is a forward and back substitution. Exterior CVs are held at the outdoor temperature.

Two face models:
- "series" (upstream sbsim's newer solvers): two half-CV resistances in series over the narrower shared
  face, and the outside film 1/h in series with the exposed half CV. The matrix is symmetric, and the heat
  one CV loses through a face is the heat its neighbour gains, so energy is conserved to rounding.
- "owner" (sbsim's TF solver): each CV's face conductance is its own k over its own extent, and an exposed
  face is the film h alone. Between CVs of different materials the two sides disagree, so heat is made or
  lost at such faces; it is kept to check the direct solve against the Jacobi one (the same matrix).

Interior mass (as upstream sbsim has it): every air CV has one mass node of conductivity k_m, density rho_m
and heat capacity c_m, coupled to that CV's air by K = k_m u v / z and storing rho_m c_m u v z. The node is
eliminated exactly from the linear system (its balance is linear in the air temperature), so it adds no
unknown: T_m = (K T_air + S T_m^-) / (K + S) with S = rho_m c_m u v z / dt.

Interior radiation (`sbdata.sim.thermal.radiation`): each room's wall CVs exchange longwave radiation through one
node of the room, linearised, so the node (which stores nothing) is one more unknown of the same matrix, after
the N CVs; the matrix stays symmetric and the exchange conserves energy.

Imports only the simulator core (config), `plan` and `radiation`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp
from scipy.sparse.linalg import splu

from sbdata.sim.config import BuildingConfig, Material
from sbdata.sim.plan.floorplan import EXTERIOR, FloorPlan
from sbdata.sim.thermal.radiation import radiant_surfaces

FACE_MODELS = ("series", "owner")


@dataclass(frozen=True)
class ImplicitGrid:
    """The factored backward-Euler system of a floor plan. Per-unknown arrays are (N,), N = non-exterior CVs."""

    shape: tuple[int, int]
    unknowns: np.ndarray  # flat indices (row-major) of the non-exterior CVs, in unknown order
    storage: np.ndarray  # W/K: C/dt of each CV (rho c u v z / dt, c once)
    ambient: np.ndarray  # W/K from each CV to the outdoor air through its exposed faces
    mass_storage: np.ndarray  # W/K: S = rho_m c_m u v z / dt of each CV's mass node (0: none)
    mass_coupling: np.ndarray  # W/K: K = k_m u v / z between a CV's air and its mass node (0: none)
    face_from: np.ndarray  # (F,) unknown index of each face's first CV, with the conductance it sees
    face_to: np.ndarray  # (F,) the second CV's
    face_g: np.ndarray  # (F,) W/K: the conductance in the first CV's balance
    face_g_back: np.ndarray  # (F,) W/K: in the second CV's balance (equal to face_g for "series")
    time_step: float
    matrix: sp.csr_matrix  # A (N + R, N + R), W/K: the CVs, then the R rooms' radiant nodes
    factor: object  # scipy's SuperLU of A
    radiant_from: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))  # (S,) a surface's CV unknown
    radiant_node: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))  # (S,) its room's node, 0..R-1
    radiant_g: np.ndarray = field(default_factory=lambda: np.zeros(0))  # (S,) W/K between them
    n_radiant: int = 0  # R: rooms with radiant nodes (Physics.interior_radiation)

    @property
    def n(self) -> int:
        return len(self.unknowns)

    def padded(self, b: np.ndarray) -> np.ndarray:
        """(B, N) CV values followed by R zeros for the radiant nodes (which take no heat and store none)."""
        if not self.n_radiant:
            return b
        return np.concatenate([b, np.zeros((b.shape[0], self.n_radiant))], axis=1)

    def mass_weight(self) -> np.ndarray:
        """K S / (K + S) per CV (W/K): what an eliminated mass node adds to its CV's diagonal."""
        return _mass_weight(self.mass_coupling, self.mass_storage)


def _mass_weight(coupling: np.ndarray, storage: np.ndarray) -> np.ndarray:
    total = coupling + storage
    return np.divide(coupling * storage, total, out=np.zeros(len(total)), where=total > 0)


def _materials(fp: FloorPlan, cfg: BuildingConfig) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per-CV conductivity (W/m/K), density (kg/m3) and heat capacity (J/kg/K), as intended (no gin swap)."""
    k = np.full(fp.shape, cfg.air.conductivity)
    rho = np.full(fp.shape, cfg.air.density)
    cp = np.full(fp.shape, cfg.air.heat_capacity)
    for mask, m in ((fp.interior_wall, cfg.interior_wall), (fp.exterior_wall, cfg.exterior_wall)):
        k[mask], rho[mask], cp[mask] = m.conductivity, m.density, m.heat_capacity
    return k, rho, cp


def build_implicit_grid(
    fp: FloorPlan, cfg: BuildingConfig, mass: Material | None = None, faces: str = "series", radiation: bool = False
) -> ImplicitGrid:
    """Assemble and factor the backward-Euler system of `fp` with `cfg`'s materials, CV size, floor height,
    outside film and time step; `mass` gives every air CV an interior-mass node of that material; `radiation`
    lets the walls of each room exchange longwave radiation (`sbdata.sim.thermal.radiation`)."""
    if faces not in FACE_MODELS:
        raise ValueError(f"unknown face model {faces!r}: allowed are {', '.join(FACE_MODELS)}")
    if mass is not None and not (mass.conductivity > 0 and mass.density > 0 and mass.heat_capacity > 0):
        raise ValueError(f"interior mass needs a positive conductivity, density and heat capacity, got {mass}")
    h_cells, w_cells = fp.shape
    dt, dx, z, h = cfg.time_step_s, cfg.cell_size_m, cfg.floor_height_m, cfg.convection_coefficient
    k, rho, cp = _materials(fp, cfg)
    u = np.where(fp.exposed_left | fp.exposed_right, dx / 2, dx)  # extent normal to the left/right faces
    v = np.where(fp.exposed_top | fp.exposed_bottom, dx / 2, dx)  # normal to the top/bottom faces
    inside = ~fp.exterior
    unknowns = np.flatnonzero(inside.ravel())
    index = np.full(h_cells * w_cells, -1)
    index[unknowns] = np.arange(len(unknowns))
    index = index.reshape(fp.shape)
    flat = lambda a: a.ravel()[unknowns]  # noqa: E731 - per-CV values in unknown order

    storage = flat(rho * cp * u * v * z / dt)
    # Exposed faces: film and half CV in series ("series"), or the film alone ("owner", sbsim's).
    film = lambda area, extent: area / (1.0 / h + extent / (2 * k)) if faces == "series" else area * h  # noqa: E731
    ambient = np.zeros(fp.shape)
    for exposed, area, extent in (
        (fp.exposed_left | fp.exposed_right, v * z, u),
        (fp.exposed_top | fp.exposed_bottom, u * z, v),
    ):  # a CV has at most one exposed face of each orientation
        ambient += np.where(exposed, film(area, extent), 0.0)
    ambient = flat(ambient)

    # Faces between two CVs that are not exterior space: between two unknowns a face of the matrix; between an
    # unknown and a CV held at the outdoor temperature (one with at most one neighbour) a coupling to it.
    pinned = (fp.exterior & (fp.plan != EXTERIOR)).ravel()
    froms, tos, g_fwd, g_back = [], [], [], []
    ambient_flat = np.zeros(h_cells * w_cells)
    ambient_flat[unknowns] = ambient
    cell = np.arange(h_cells * w_cells).reshape(fp.shape)
    for axis, extent, width in ((1, u, v), (0, v, u)):  # faces between columns (left/right), then rows
        a = (slice(None), slice(0, -1)) if axis == 1 else (slice(0, -1), slice(None))
        b = (slice(None), slice(1, None)) if axis == 1 else (slice(1, None), slice(None))
        ca, cb = cell[a].ravel(), cell[b].ravel()
        ka, kb, la, lb = k[a].ravel(), k[b].ravel(), extent[a].ravel(), extent[b].ravel()
        if faces == "series":
            ga = gb = np.minimum(width[a], width[b]).ravel() * z / (la / (2 * ka) + lb / (2 * kb))
        else:
            ga, gb = width[a].ravel() * z * ka / la, width[b].ravel() * z * kb / lb
        ia, ib = index.ravel()[ca], index.ravel()[cb]
        both = (ia >= 0) & (ib >= 0)
        froms.append(ia[both]), tos.append(ib[both]), g_fwd.append(ga[both]), g_back.append(gb[both])
        to_pinned_a = (ia >= 0) & pinned[cb]
        to_pinned_b = (ib >= 0) & pinned[ca]
        np.add.at(ambient_flat, ca[to_pinned_a], ga[to_pinned_a])
        np.add.at(ambient_flat, cb[to_pinned_b], gb[to_pinned_b])
    ambient = ambient_flat[unknowns]
    face_from, face_to = np.concatenate(froms), np.concatenate(tos)
    face_g, face_g_back = np.concatenate(g_fwd), np.concatenate(g_back)

    n = len(unknowns)
    mass_storage, mass_coupling = np.zeros(n), np.zeros(n)
    if mass is not None:
        air = flat(fp.zone_id >= 0)
        uv = flat(u * v)
        mass_storage[air] = mass.density * mass.heat_capacity * uv[air] * z / dt
        mass_coupling[air] = mass.conductivity * uv[air] / z
    radiant_from, radiant_node, radiant_g, n_radiant = np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros(0), 0
    if radiation:
        surfaces = radiant_surfaces(fp, cfg)
        radiant_from, radiant_node = index.ravel()[surfaces.cell], surfaces.node
        radiant_g, n_radiant = surfaces.conductance, surfaces.n_nodes
    size = n + n_radiant
    diagonal = np.concatenate([storage + ambient + _mass_weight(mass_coupling, mass_storage), np.zeros(n_radiant)])
    np.add.at(diagonal, face_from, face_g)
    np.add.at(diagonal, face_to, face_g_back)
    np.add.at(diagonal, radiant_from, radiant_g)
    np.add.at(diagonal, n + radiant_node, radiant_g)
    rows = np.concatenate([np.arange(size), face_from, face_to, radiant_from, n + radiant_node])
    cols = np.concatenate([np.arange(size), face_to, face_from, n + radiant_node, radiant_from])
    values = np.concatenate([diagonal, -face_g, -face_g_back, -radiant_g, -radiant_g])
    matrix = sp.csr_matrix((values, (rows, cols)), shape=(size, size))
    factor = splu(matrix.tocsc(), permc_spec="MMD_AT_PLUS_A", options={"SymmetricMode": faces == "series"})
    return ImplicitGrid(
        shape=fp.shape, unknowns=unknowns, storage=storage, ambient=ambient, mass_storage=mass_storage,
        mass_coupling=mass_coupling, face_from=face_from, face_to=face_to, face_g=face_g, face_g_back=face_g_back,
        time_step=dt, matrix=matrix, factor=factor, radiant_from=radiant_from, radiant_node=radiant_node,
        radiant_g=radiant_g, n_radiant=n_radiant,
    )  # fmt: skip


def right_hand_side(grid: ImplicitGrid, temp: np.ndarray, mass: np.ndarray, q: np.ndarray, t_inf: np.ndarray):
    """b of every building (B, N): stored heat, heat input (W), the outdoor air and the mass nodes' stored heat.

    temp: (B, H, W) K at the start of the step; mass: (B, N) mass-node K (ignored where a CV has none);
    q: (B, H, W) W into each CV; t_inf: (B,) K."""
    batch = temp.shape[0]
    t0 = temp.reshape(batch, -1)[:, grid.unknowns]
    qq = q.reshape(batch, -1)[:, grid.unknowns]
    return grid.storage * t0 + qq + grid.ambient * np.asarray(t_inf, np.float64)[:, None] + grid.mass_weight() * mass


def implicit_step(
    grid: ImplicitGrid, temp: np.ndarray, mass: np.ndarray, q: np.ndarray, t_inf: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """One exact backward-Euler step of B buildings: (new (B, H, W) float64 grid, new (B, N) mass nodes).

    Exterior CVs take the outdoor temperature `t_inf` (B,) K; `q` (B, H, W) W enters the CVs' air."""
    temp = np.asarray(temp, np.float64)
    batch = temp.shape[0]
    t_inf = np.asarray(t_inf, np.float64).reshape(batch)
    b = grid.padded(right_hand_side(grid, temp, mass, q, t_inf))
    solved = grid.factor.solve(np.ascontiguousarray(b.T)).T
    return _finish(grid, solved[:, : grid.n], mass, t_inf, temp.shape)


def iterative_step(
    grid: ImplicitGrid,
    temp: np.ndarray,
    mass: np.ndarray,
    q: np.ndarray,
    t_inf: np.ndarray,
    tolerance_k: float = 1e-5,
    limit: int = 100_000,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """`implicit_step` by conjugate gradients (Jacobi-preconditioned, from the step's start temperatures) instead
    of the factorisation, for the symmetric "series" system. Each building iterates until its error is provably
    <= `tolerance_k` K in every CV: A is strictly diagonally dominant by what each CV stores and loses outside
    (s_i), so |T - T_exact| <= max|residual| / min(s) (Varah's bound). Returns the new grid, mass nodes and
    iterations (B,)."""
    if not np.array_equal(grid.face_g, grid.face_g_back):
        raise ValueError("the iterative solve needs the symmetric 'series' face model")
    if grid.n_radiant:
        raise ValueError("the iterative solve's error bound needs every unknown to store heat: no radiant nodes")
    temp = np.asarray(temp, np.float64)
    batch = temp.shape[0]
    t_inf = np.asarray(t_inf, np.float64).reshape(batch)
    b = right_hand_side(grid, temp, mass, q, t_inf)
    inverse_diagonal = 1.0 / grid.matrix.diagonal()
    residual_limit = tolerance_k * np.min(grid.storage + grid.ambient + grid.mass_weight())  # W
    solved = temp.reshape(batch, -1)[:, grid.unknowns].copy()
    iterations = np.zeros(batch, np.int64)
    for i in range(batch):
        x = solved[i]
        r = b[i] - grid.matrix @ x
        z = inverse_diagonal * r
        p = z.copy()
        rz = r @ z
        while iterations[i] < limit:
            iterations[i] += 1
            ap = grid.matrix @ p
            alpha = rz / (p @ ap)
            x += alpha * p
            r -= alpha * ap
            if np.max(np.abs(r)) <= residual_limit:
                break
            z = inverse_diagonal * r
            rz, rz_old = r @ z, rz
            p = z + (rz / rz_old) * p
    new, new_mass = _finish(grid, solved, mass, t_inf, temp.shape)
    return new, new_mass, iterations


def _finish(grid: ImplicitGrid, solved: np.ndarray, mass: np.ndarray, t_inf: np.ndarray, shape) -> tuple:
    """The solved unknowns (B, N) as grids, with the exterior at `t_inf`, and the mass nodes that follow them."""
    batch = solved.shape[0]
    new = np.broadcast_to(t_inf[:, None], (batch, grid.shape[0] * grid.shape[1])).copy()
    new[:, grid.unknowns] = solved
    total = grid.mass_coupling + grid.mass_storage
    new_mass = np.divide(
        grid.mass_coupling * solved + grid.mass_storage * mass, total, out=np.array(mass, np.float64), where=total > 0
    )
    return new.reshape(shape), new_mass


def heat_balance(
    grid: ImplicitGrid,
    before: tuple[np.ndarray, np.ndarray],
    after: tuple[np.ndarray, np.ndarray],
    q: np.ndarray,
    t_inf: np.ndarray,
) -> dict[str, np.ndarray]:
    """Where one step's heat went, per building (B,), in J: `input` (q), `stored_air` (the CVs), `stored_mass`
    (the mass nodes), `lost` (to the outdoor air) and `made` (by faces whose two sides disagree: 0 for the
    "series" model), with `residual` = input - stored_air - stored_mass - lost - made (rounding only)."""
    (t0, m0), (t1, m1) = before, after
    batch, dt = t0.shape[0], grid.time_step
    x0 = t0.reshape(batch, -1)[:, grid.unknowns]
    x1 = t1.reshape(batch, -1)[:, grid.unknowns]
    t_inf = np.asarray(t_inf, np.float64).reshape(batch, 1)
    qq = q.reshape(batch, -1)[:, grid.unknowns]
    stored_air = (grid.storage * (x1 - x0)).sum(axis=1) * dt
    stored_mass = (grid.mass_storage * (m1 - m0)).sum(axis=1) * dt
    lost = (grid.ambient * (x1 - t_inf)).sum(axis=1) * dt
    gap = x1[:, grid.face_to] - x1[:, grid.face_from]  # a face's heat into its first CV per W/K
    made = ((grid.face_g - grid.face_g_back) * gap).sum(axis=1) * dt  # first CV gains g*gap, second loses g_back*gap
    heat_in = qq.sum(axis=1) * dt
    return {
        "input": heat_in,
        "stored_air": stored_air,
        "stored_mass": stored_mass,
        "lost": lost,
        "made": made,
        "residual": heat_in + made - stored_air - stored_mass - lost,
    }
