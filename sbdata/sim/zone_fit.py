"""Fit the zone fidelity to the grid: record grid trajectories as node temperatures, then least squares.

`record` steps a grid-fidelity building under per-building policies and keeps, for every step, the
node temperatures before and after it (each node the mean of its cells, `zone_model.cell_nodes`),
the heat each zone's VAV put into the solve, the outdoor temperature and the air handler's return
temperature. `fit` turns trajectories into `ZoneParams`: for every node one least-squares fit of
its one-step change on physically signed differences,

    x_p' - x_p = sum_o g_po (x_o - x_p) + sum_j h_pj (y_j - x_p) + u_p (T_inf - x_p) + b_p q_z,

over the other nodes o of its zone and the mean temperatures y_j of the zones next to it. A
building at one uniform temperature equal to the outside with no heat therefore stays there.

With `modes` (`residual_modes`: per zone, the leading patterns of grid snapshots' fields less their node
means), the state carries each mode's coefficient after the nodes. A node's change then also depends on
its zone's modes (either sign), and a mode's change on its own decay (>= 0), its zone's other modes, the
differences of its zone's and neighbours' nodes, the outdoor temperature and the zone's heat (either
sign). Such a network is not stable by construction (fitted freely, a winter network's modes grew by up
to 1.8% a step), so `fit` refits without modes every zone that an eigenvector above 1 lives in, until
none is left; `meta["zones_without_modes"]` names them (bench/zone_limits.py, docs/validation.md).
"""

from __future__ import annotations

import sys
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import scipy.sparse as sp
from scipy.optimize import nnls
from tqdm import tqdm

from sbdata.jsonfiles import write_atomic
from sbdata.sim.simulator import Building, reset, step
from sbdata.sim.thermal.zone_model import (
    AIR_LAYERS,
    LAYER_EDGES_CELLS,
    MASS_LAYER,
    MODE_LAYER,
    SHELL_LAYER,
    WALL_LAYER,
    ZoneParams,
    air_nodes,
    cell_nodes,
    fields_to_state,
    node_means,
    zone_adjacency,
)

# A policy for recording: (UTC times (B,), step index) -> native (water_k, air_k), each (B,), and optionally a
# third entry, (Z,) offsets (K) added to the zone temperatures its thermostats read (see `record`).
RecordPolicy = Callable[[np.ndarray, int], tuple[np.ndarray, ...]]


@dataclass
class Trajectory:
    """One recorded batch: (N, B, ...) arrays over N steps of B buildings."""

    nodes_pre: np.ndarray  # (N, B, n) K
    nodes_post: np.ndarray  # (N, B, n) K
    heat_w: np.ndarray  # (N, B, Z) VAV heat (and any internal and solar gains) that entered the step's solve
    outside_k: np.ndarray  # (N, B) T_inf(t_k)
    rec_k: np.ndarray  # (N, B) the grid's return temperature at t_k, before the solve
    zone_post: np.ndarray  # (N, B, Z) the grid's own zone means after each step
    cost_usd: np.ndarray  # (N, B) electricity + gas cost of each step
    co2_kg: np.ndarray  # (N, B)

    @staticmethod
    def concat(items: Sequence[Trajectory]) -> Trajectory:
        return Trajectory(*(np.concatenate([getattr(t, f) for t in items], axis=1) for f in Trajectory.fields()))

    @staticmethod
    def fields() -> tuple[str, ...]:
        return ("nodes_pre", "nodes_post", "heat_w", "outside_k", "rec_k", "zone_post", "cost_usd", "co2_kg")

    @staticmethod
    def cached(path: Path | None, make: Callable[[], Trajectory]) -> Trajectory:
        """The trajectory saved at `path`, or `make()`'s, saved there (`path` None: made, not kept)."""
        if path is not None and path.exists():
            with np.load(path) as d:
                return Trajectory(**{f: d[f] for f in Trajectory.fields()})
        traj = make()
        if path is not None:
            path.parent.mkdir(parents=True, exist_ok=True)
            write_atomic(path, lambda file: np.savez(file, **{f: getattr(traj, f) for f in Trajectory.fields()}))
        return traj


def record(
    building: Building,
    start_utc: float,
    initial_temp: float | np.ndarray,
    policies: Sequence[RecordPolicy],
    n_steps: int,
    seeds: Sequence[int] | None = None,
    layer_edges: tuple[int, int] = LAYER_EDGES_CELLS,
    progress: bool = False,
    centre_cells: int = 0,
    modes: sp.csr_matrix | None = None,
    snapshot: Callable[[int, np.ndarray], None] | None = None,
) -> Trajectory:
    """Run `len(policies)` grid buildings side by side for `n_steps` and record them as nodes.

    modes: the state's modes (`residual_modes`), recorded after the nodes. snapshot(k, fields): called
    with the (B, H*W) float32 fields before step k and, with k = n_steps, after the last.

    A policy that returns a third entry biases its building's thermostat sensors by those (Z,) offsets (K)
    for the step: the thermostats and VAVs act on the biased zone temperatures, and the grid gets the heat
    they decide. That lets neighbouring zones heat independently, which building-wide setpoints never do
    (identification only: `sbdata.fit_zone.excitation_policies`).
    """
    if building.fidelity != "grid":
        raise ValueError("record() needs a grid-fidelity building")
    b = len(policies)
    cell_node, zl = cell_nodes(building.floorplan, layer_edges, centre_cells)
    n = len(zl)
    state = reset(building, start_utc, b, initial_temp, seeds=list(seeds or range(b)), n_steps=n_steps)
    out = {f: [] for f in Trajectory.fields()}

    def nodes() -> np.ndarray:
        fields = state.temp.reshape(b, -1)
        mass = None
        if state.mass is not None:  # the mass under each air CV (elsewhere the CV's own temperature, unused)
            mass = np.array(fields, np.float64)
            mass[:, building.thermal.implicit.unknowns] = state.mass
        return fields_to_state(cell_node, n, modes, fields, mass, zl[:, 1])

    for k in tqdm(range(n_steps), disable=not progress, file=sys.stderr, unit="step", desc="recording"):
        actions = [p(state.t[i : i + 1], k) for i, p in enumerate(policies)]
        water = np.concatenate([np.atleast_1d(a[0]) for a in actions]).astype(np.float64)
        air = np.concatenate([np.atleast_1d(a[1]) for a in actions]).astype(np.float64)
        if any(len(a) > 2 for a in actions):
            bias = np.zeros_like(state.zone_temp)
            for i, a in enumerate(actions):
                if len(a) > 2:
                    bias[i] = a[2]
            state.zone_temp = state.zone_temp + bias  # the step sets it to the true zone means again
        if snapshot is not None:
            snapshot(k, state.temp.reshape(b, -1))
        before = nodes()
        heat = state.zone_q.copy() if building.physics.heat_lag_one_step else None
        o = step(building, state, water, air)
        out["nodes_pre"].append(before)
        out["nodes_post"].append(nodes())
        heat = heat if heat is not None else o["q_zone_w"]
        out["heat_w"].append(heat + o["gains_w"] if "gains_w" in o else heat)  # gains enter the solve as VAV heat
        out["outside_k"].append(o["outside_temp_solve"])
        out["rec_k"].append(o["t_rec_solve"])
        out["zone_post"].append(o["zone_temp_post"])
        out["cost_usd"].append(o["electricity_cost_usd"] + o["gas_cost_usd"])
        out["co2_kg"].append(o["co2_kg"])
    if snapshot is not None:
        snapshot(n_steps, state.temp.reshape(b, -1))
    return Trajectory(**{f: np.stack(v) for f, v in out.items()})


def node_residuals(cell_node: np.ndarray, n_nodes: int, fields: np.ndarray) -> np.ndarray:
    """(B, cells in nodes) float32: fields (B, H*W) less their node means, at the cells of `cell_node` >= 0."""
    inside = cell_node >= 0
    means = node_means(cell_node, n_nodes, fields)
    return (fields[:, inside] - means[:, cell_node[inside]]).astype(np.float32)


def residual_modes(cell_node: np.ndarray, node_zone: np.ndarray, residuals: np.ndarray, per_zone: int) -> sp.csr_matrix:
    """(Z * per_zone, H*W) modes: per zone, the `per_zone` leading POD patterns of snapshot residuals.

    residuals: (S, cells in nodes) from `node_residuals`. Each mode is a unit vector over its zone's cells
    with zero mean over every node (a mix of residuals), so projecting a field on it ignores the node
    means; modes are ordered zone by zone, the strongest first, with a fixed sign (largest weight > 0).
    """
    inside = np.flatnonzero(cell_node >= 0)
    zone_of_cell = node_zone[cell_node[inside]]
    n_zones = int(node_zone.max()) + 1
    rows, cols, vals = [], [], []
    for z in range(n_zones):
        cells = np.flatnonzero(zone_of_cell == z)
        r = residuals[:, cells].astype(np.float64)
        # Method of snapshots: the eigenvectors of the (S, S) Gram matrix give the leading patterns.
        lam, v = np.linalg.eigh(r @ r.T)
        order = np.argsort(lam)[::-1][:per_zone]
        if min(len(order), len(cells)) < per_zone or lam[order[-1]] <= 1e-12 * max(lam[order[0]], 1e-300):
            raise ValueError(f"zone {z}: the snapshots do not span {per_zone} modes; take more or fewer")
        patterns = v[:, order].T @ r  # (per_zone, cells)
        # Exactly zero over every node (the float32 snapshots leave ~1e-8), then orthonormal.
        node = cell_node[inside[cells]]
        _, local = np.unique(node, return_inverse=True)
        n_local = local.max() + 1
        for mode in patterns:
            mode -= (np.bincount(local, weights=mode, minlength=n_local) / np.bincount(local, minlength=n_local))[local]
        q, _ = np.linalg.qr(patterns.T)
        for k, mode in enumerate(q.T):
            mode = mode * np.sign(mode[np.argmax(np.abs(mode))])
            rows.append(np.full(len(cells), z * per_zone + k))
            cols.append(inside[cells])
            vals.append(mode)
    return sp.csr_matrix(
        (np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(n_zones * per_zone, len(cell_node))
    )


def fit(
    building: Building,
    data: Trajectory,
    layer_edges: tuple[int, int] = LAYER_EDGES_CELLS,
    ridge: float = 1e-6,
    horizon: int = 12,
    meta: dict | None = None,
    centre_cells: int = 0,
    modes: sp.csr_matrix | None = None,
) -> ZoneParams:
    """Least-squares `ZoneParams` of `building`'s plan from recorded grid trajectories.

    horizon: steps per fitted window. Each sample is a node's change over `horizon` steps against the
    sum of its per-step regressors over the window; the shuffle makes node means noisy step to step,
    and windows keep that noise from biasing the couplings low.
    """
    fp = building.floorplan
    cell_node, zl = cell_nodes(fp, layer_edges, centre_cells)
    n_modes = 0 if modes is None else modes.shape[0]
    mass_of = air_nodes(zl[:, 1]) if has_mass(building) else np.zeros(0, int)  # the air node of each mass node
    expected = cell_node.max() + 1 + len(mass_of) + n_modes
    if expected != data.nodes_pre.shape[-1]:
        raise ValueError(
            f"the trajectories hold {data.nodes_pre.shape[-1]} nodes, the layout (layer_edges {layer_edges}, "
            f"centre_cells {centre_cells}, {len(mass_of)} mass nodes, {n_modes} modes) gives {expected}: record "
            "them with the same layout"
        )
    n_grid_nodes = len(zl)
    zl = np.vstack([zl, np.stack([zl[mass_of, 0], np.full(len(mass_of), MASS_LAYER)], axis=1)])
    mass_node = dict(zip(mass_of.tolist(), range(n_grid_nodes, n_grid_nodes + len(mass_of)), strict=True))
    n_cell, z = len(zl), fp.n_zones
    per_zone = n_modes // z
    if n_modes:
        mode_zone = zl[cell_node[modes.indices[modes.indptr[:-1]]], 0]
        if n_modes % z or not np.array_equal(mode_zone, np.repeat(np.arange(z), per_zone)):
            raise ValueError("modes: expected the same number of modes for every zone, zone by zone")
        zl = np.vstack([zl, np.stack([mode_zone, np.full(n_modes, MODE_LAYER)], axis=1)])
    n = len(zl)
    counts = np.bincount(cell_node[cell_node >= 0], minlength=n).astype(np.float64)
    is_air = np.isin(zl[:, 1], AIR_LAYERS)  # modes are not air
    air_counts = np.where(is_air, counts, 0.0)
    zone_cells = np.bincount(zl[:, 0], weights=air_counts, minlength=z)
    weight = air_counts / zone_cells[zl[:, 0]]
    adj = zone_adjacency(fp)

    if not 1 <= horizon <= data.nodes_pre.shape[0]:
        raise ValueError(f"horizon must be in [1, {data.nodes_pre.shape[0]}] steps, got {horizon}")
    x0 = data.nodes_pre
    q = data.heat_w
    t_out = data.outside_k
    change = data.nodes_post[horizon - 1 :] - x0[: len(x0) - horizon + 1]

    nodes_of_zone = [np.flatnonzero((zl[:, 0] == i) & (zl[:, 1] != MODE_LAYER)) for i in range(z)]
    modes_of_zone = [n_cell + i * per_zone + np.arange(per_zone) for i in range(z)]
    # The node that touches the outside: the outermost wall layer, or the air nearest the exterior wall.
    outermost = np.array(
        [
            max(w) if (w := [x for x in zl[nodes, 1] if x in (WALL_LAYER, SHELL_LAYER)]) else zl[nodes, 1].min()
            for nodes in nodes_of_zone
        ]
    )

    def node_row(p: int, with_modes: bool) -> tuple[dict, float, float]:
        """Node p's row of A, its e and its heat gain."""
        zone = zl[p, 0]
        # The modes are patterns of the air and wall field; a mass node reads only its air node.
        own_modes = modes_of_zone[zone] if with_modes and zl[p, 1] != MASS_LAYER else []
        # A mass node exchanges heat with the air above it only; the air with its own mass node only.
        others = [o for o in nodes_of_zone[zone] if o != p and zl[o, 1] != MASS_LAYER]
        if zl[p, 1] == MASS_LAYER:
            others = [mass_of[p - n_grid_nodes]]
        elif p in mass_node:
            others.append(mass_node[p])
        # Heat crosses a shared wall between air near it on both sides: couple to each air node of the
        # neighbouring zones, not to their means (which their cold outer layers drag down).
        others += [o for j in adj[zone].indices for o in nodes_of_zone[j] if is_air[o]] if is_air[p] else []
        xp = x0[..., p]
        columns = [x0[..., o] - xp for o in others]
        # Only the outermost node of a zone touches the outside; only air nodes take VAV heat.
        touches_outside = zl[p, 1] == SHELL_LAYER or (zl[p, 1] == outermost[zone])
        columns += [
            t_out - xp if touches_outside else np.zeros_like(xp),
            q[..., zone] if is_air[p] else np.zeros_like(xp),
        ]
        # Where in the zone its heat sits: its modes, with either sign.
        columns += [x0[..., m] for m in own_modes] + [-x0[..., m] for m in own_modes]
        # Every coupling and the heat gain are >= 0 (heat flows down gradients): non-negative least squares,
        # which also keeps A non-negative with row sums <= 1, so the network is stable.
        coef = _window_nnls(columns, change[:, :, p], horizon, ridge)
        # A node cannot give away more than it has in one step: cap the difference weights at 1 in total,
        # which keeps A's diagonal >= 0 (no overshoot) as well as its rows <= 1.
        n_o = len(others)
        weights = coef[: n_o + 1]
        if weights.sum() > 1.0:
            coef[: n_o + 1] = weights / weights.sum()
        # A: x_p' = x_p (1 - sum of difference weights) + sum coef * x_other (+ zone means via `mean`).
        diag = 1.0 - coef[: n_o + 1].sum()
        row = {p: diag}
        for o, g in zip(others, coef[:n_o], strict=True):
            row[o] = row.get(o, 0.0) + g
        signed = coef[n_o + 2 : n_o + 2 + len(own_modes)] - coef[n_o + 2 + len(own_modes) :]
        for m, g in zip(own_modes, signed, strict=True):
            row[m] = g
        return row, coef[n_o], coef[n_o + 1]

    def mode_row(p: int) -> tuple[dict, float, float]:
        """Mode p's row of A, its e and its heat gain."""
        zone = zl[p, 0]
        # A mode decays (its pattern spreads out), is fed by its zone's other modes, and changes with the
        # differences that move heat inside the zone: between its nodes, to the neighbours' air, to the
        # outside, and with the zone's heat. The decay is >= 0 and the rest takes either sign.
        ref = nodes_of_zone[zone][0]
        others = [o for o in nodes_of_zone[zone] if o != ref]
        others += [o for j in adj[zone].indices for o in nodes_of_zone[j] if is_air[o]]
        fed_by = [m for m in modes_of_zone[zone] if m != p]
        xr = x0[..., ref]
        signed = [x0[..., m] for m in fed_by] + [x0[..., o] - xr for o in others] + [t_out - xr, q[..., zone]]
        columns = [-x0[..., p]] + signed + [-c for c in signed]
        coef = _window_nnls(columns, change[:, :, p], horizon, ridge)
        decay = min(coef[0], 1.0)
        coef = coef[1 : 1 + len(signed)] - coef[1 + len(signed) :]
        row = {p: 1.0 - decay}
        for m, g in zip(fed_by, coef[: len(fed_by)], strict=True):
            row[m] = g
        between = coef[len(fed_by) : len(fed_by) + len(others)]
        for o, g in zip(others, between, strict=True):
            row[o] = row.get(o, 0.0) + g
        row[ref] = row.get(ref, 0.0) - between.sum() - coef[-2]
        return row, coef[-2], coef[-1]

    fitted = {p: node_row(p, True) for p in range(n_cell)} | {p: mode_row(p) for p in range(n_cell, n)}
    # A zone keeps its modes only if the network stays stable with them: the zones an unstable eigenvector
    # lives in are refitted without (their node rows read no modes, their modes decay at once).
    without_modes: set[int] = set()
    while True:
        a, e, bq = _assemble(fitted, n, z, zl)
        if not n_modes:
            break
        radius, unstable = _unstable_zones(a, zl[:, 0], z)
        if radius <= 1.0 + 1e-9 or unstable <= without_modes:
            break
        for zone in unstable - without_modes:
            for p in nodes_of_zone[zone]:
                fitted[p] = node_row(p, False)
            for p in modes_of_zone[zone]:
                fitted[p] = ({}, 0.0, 0.0)
        without_modes |= unstable

    if n_modes and radius > 1.0 + 1e-9:
        warnings.warn(
            f"the fitted network with {n_modes} modes is unstable: A's spectral radius is {radius:.5f} > 1, so "
            f"a pattern grows by {radius ** (86400.0 / building.dt):.3g}x a day",
            stacklevel=2,
        )
    # Return-air readout: rec = alpha * air mean + beta * exterior-wall mean + r_out * T_inf + r_0.
    air_share = air_counts / air_counts.sum()
    wall = ~is_air
    outer_share = np.where(wall, counts, 0.0) / max(counts[wall].sum(), 1.0)
    design = np.stack([x0 @ air_share, x0 @ outer_share, t_out, np.ones_like(t_out)], axis=-1).reshape(-1, 4)
    r, *_ = np.linalg.lstsq(design, data.rec_k.reshape(-1), rcond=None)
    return ZoneParams(
        node_zone=zl[:, 0],
        node_layer=zl[:, 1],
        node_weight=weight,
        a=a,
        bq=bq,
        e=e,
        c=np.zeros(n),
        rec_weight=r[0] * air_share + r[1] * outer_share,
        rec_out=float(r[2]),
        rec_const=float(r[3]),
        layer_edges=layer_edges,
        meta=dict(meta or {}) | ({"zones_without_modes": sorted(without_modes)} if n_modes else {}),
        centre_cells=centre_cells,
        modes=modes,
    )


def has_mass(building: Building) -> bool:
    """Whether `building`'s grid carries interior-mass nodes (the direct solve with `Physics.interior_mass`)."""
    return getattr(building.thermal, "implicit", None) is not None and building.physics.interior_mass


def _assemble(fitted: dict[int, tuple[dict, float, float]], n: int, z: int, zl: np.ndarray):
    """A (n, n), e (n,) and Bq (n, Z) from each node's (row, e, heat gain)."""
    rows, cols, vals = [], [], []
    e = np.zeros(n)
    for p in range(n):
        row, e[p], _ = fitted[p]
        rows += [p] * len(row)
        cols += list(row)
        vals += list(row.values())
    gain = np.array([fitted[p][2] for p in range(n)])
    a = sp.csr_matrix((vals, (rows, cols)), shape=(n, n))
    return a, e, sp.csr_matrix((gain, (np.arange(n), zl[:, 0])), shape=(n, z))


def _unstable_zones(a: sp.csr_matrix, node_zone: np.ndarray, z: int) -> tuple[float, set[int]]:
    """A's spectral radius, and the zones holding >= 5% of an eigenvector whose eigenvalue exceeds 1."""
    w, v = np.linalg.eig(a.toarray())
    zones: set[int] = set()
    for i in np.flatnonzero(np.abs(w) > 1.0 + 1e-9):
        share = np.bincount(node_zone, weights=np.abs(v[:, i]) ** 2, minlength=z)
        zones |= set(np.flatnonzero(share >= 0.05 * share.sum()).tolist())
    return float(np.abs(w).max()), zones


def _window_nnls(columns: list[np.ndarray], change: np.ndarray, horizon: int, ridge: float) -> np.ndarray:
    """Non-negative ridge least squares of a node's change over `horizon`-step windows on the window sums of
    its per-step regressors `columns` (each (N, B)), on columns scaled to unit RMS; coefficients unscaled."""
    design = _window_sum(np.stack(columns, axis=-1), horizon).reshape(-1, len(columns))
    scale = np.sqrt((design**2).mean(axis=0))
    scale[scale == 0] = 1.0
    d = design / scale
    k = d.shape[1]
    lhs = np.vstack([d, np.sqrt(ridge * len(d)) * np.eye(k)])
    return nnls(lhs, np.concatenate([change.reshape(-1), np.zeros(k)]), maxiter=50 * k)[0] / scale


def _window_sum(a: np.ndarray, h: int) -> np.ndarray:
    """Sums of `h` consecutive entries along axis 0: (N, ...) -> (N - h + 1, ...)."""
    c = np.concatenate([np.zeros_like(a[:1]), np.cumsum(a, axis=0)])
    return c[h:] - c[:-h]
