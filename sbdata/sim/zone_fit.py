"""Fit the zone fidelity to the grid: record grid trajectories as node temperatures, then least squares.

`record` steps a grid-fidelity building under per-building policies and keeps, for every step, the
node temperatures before and after it (each node the mean of its cells, `zone_model.cell_nodes`),
the heat each zone's VAV put into the solve, the outdoor temperature and the air handler's return
temperature. `fit` turns trajectories into `ZoneParams`: for every node one least-squares fit of
its one-step change on physically signed differences,

    x_p' - x_p = sum_o g_po (x_o - x_p) + sum_j h_pj (y_j - x_p) + u_p (T_inf - x_p) + b_p q_z,

over the other nodes o of its zone and the mean temperatures y_j of the zones next to it. A
building at one uniform temperature equal to the outside with no heat therefore stays there.
"""

from __future__ import annotations

import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import scipy.sparse as sp
from scipy.optimize import nnls
from tqdm import tqdm

from sbdata.sim.simulator import Building, reset, step
from sbdata.sim.zone_model import (
    AIR_LAYERS,
    LAYER_EDGES_CELLS,
    SHELL_LAYER,
    WALL_LAYER,
    ZoneParams,
    cell_nodes,
    node_means,
    zone_adjacency,
)

# A policy for recording: (UTC times (B,), step index) -> native (water_k, air_k), each (B,).
RecordPolicy = Callable[[np.ndarray, int], tuple[np.ndarray, np.ndarray]]


@dataclass
class Trajectory:
    """One recorded batch: (N, B, ...) arrays over N steps of B buildings."""

    nodes_pre: np.ndarray  # (N, B, n) K
    nodes_post: np.ndarray  # (N, B, n) K
    heat_w: np.ndarray  # (N, B, Z) VAV heat that entered the step's solve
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
            np.savez(path, **{f: getattr(traj, f) for f in Trajectory.fields()})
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
) -> Trajectory:
    """Run `len(policies)` grid buildings side by side for `n_steps` and record them as nodes."""
    if building.fidelity != "grid":
        raise ValueError("record() needs a grid-fidelity building")
    b = len(policies)
    cell_node, zl = cell_nodes(building.floorplan, layer_edges, centre_cells)
    n = len(zl)
    state = reset(building, start_utc, b, initial_temp, seeds=list(seeds or range(b)), n_steps=n_steps)
    out = {f: [] for f in Trajectory.fields()}
    for k in tqdm(range(n_steps), disable=not progress, file=sys.stderr, unit="step", desc="recording"):
        actions = [p(state.t[i : i + 1], k) for i, p in enumerate(policies)]
        water = np.concatenate([np.atleast_1d(a[0]) for a in actions]).astype(np.float64)
        air = np.concatenate([np.atleast_1d(a[1]) for a in actions]).astype(np.float64)
        before = node_means(cell_node, n, state.temp)
        heat = state.zone_q.copy() if building.physics.heat_lag_one_step else None
        o = step(building, state, water, air)
        out["nodes_pre"].append(before)
        out["nodes_post"].append(node_means(cell_node, n, state.temp))
        out["heat_w"].append(heat if heat is not None else o["q_zone_w"])
        out["outside_k"].append(o["outside_temp_solve"])
        out["rec_k"].append(o["t_rec_solve"])
        out["zone_post"].append(o["zone_temp_post"])
        out["cost_usd"].append(o["electricity_cost_usd"] + o["gas_cost_usd"])
        out["co2_kg"].append(o["co2_kg"])
    return Trajectory(**{f: np.stack(v) for f, v in out.items()})


def fit(
    building: Building,
    data: Trajectory,
    layer_edges: tuple[int, int] = LAYER_EDGES_CELLS,
    ridge: float = 1e-6,
    horizon: int = 12,
    meta: dict | None = None,
    centre_cells: int = 0,
) -> ZoneParams:
    """Least-squares `ZoneParams` of `building`'s plan from recorded grid trajectories.

    horizon: steps per fitted window. Each sample is a node's change over `horizon` steps against the
    sum of its per-step regressors over the window; the shuffle makes node means noisy step to step,
    and windows keep that noise from biasing the couplings low.
    """
    fp = building.floorplan
    cell_node, zl = cell_nodes(fp, layer_edges, centre_cells)
    if cell_node.max() + 1 != data.nodes_pre.shape[-1]:
        raise ValueError(
            f"the trajectories hold {data.nodes_pre.shape[-1]} nodes, the layout (layer_edges {layer_edges}, "
            f"centre_cells {centre_cells}) gives {cell_node.max() + 1}: record them with the same layout"
        )
    n, z = len(zl), fp.n_zones
    counts = np.bincount(cell_node[cell_node >= 0], minlength=n).astype(np.float64)
    is_air = np.isin(zl[:, 1], AIR_LAYERS)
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

    rows, cols, vals = [], [], []
    bq_rows, bq_cols, bq_vals = [], [], []
    e = np.zeros(n)
    nodes_of_zone = [np.flatnonzero(zl[:, 0] == i) for i in range(z)]
    # The node that touches the outside: the outermost wall layer, or the air nearest the exterior wall.
    outermost = np.array(
        [
            max(w) if (w := [x for x in zl[nodes, 1] if x in (WALL_LAYER, SHELL_LAYER)]) else zl[nodes, 1].min()
            for nodes in nodes_of_zone
        ]
    )
    for p in range(n):
        zone = zl[p, 0]
        others = [o for o in nodes_of_zone[zone] if o != p]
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
        design = _window_sum(np.stack(columns, axis=-1), horizon).reshape(-1, len(columns))
        scale = np.sqrt((design**2).mean(axis=0))
        scale[scale == 0] = 1.0
        d = design / scale
        target = change[:, :, p].reshape(-1)
        # Every coupling and the heat gain are >= 0 (heat flows down gradients): non-negative least squares,
        # which also keeps A non-negative with row sums <= 1, so the network is stable.
        k = d.shape[1]
        lhs = np.vstack([d, np.sqrt(ridge * len(d)) * np.eye(k)])
        coef = nnls(lhs, np.concatenate([target, np.zeros(k)]), maxiter=50 * k)[0] / scale
        # A node cannot give away more than it has in one step: cap the difference weights at 1 in total,
        # which keeps A's diagonal >= 0 (no overshoot) as well as its rows <= 1.
        weights = coef[:-1]
        if weights.sum() > 1.0:
            coef[:-1] = weights / weights.sum()
        # A: x_p' = x_p (1 - sum of difference weights) + sum coef * x_other (+ zone means via `mean`).
        diag = 1.0 - coef[: len(others) + 1].sum()
        row = {p: diag}
        for o, g in zip(others, coef[: len(others)], strict=True):
            row[o] = row.get(o, 0.0) + g
        for o, v in row.items():
            rows.append(p)
            cols.append(o)
            vals.append(v)
        e[p] = coef[-2]
        bq_rows.append(p)
        bq_cols.append(zone)
        bq_vals.append(coef[-1])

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
        a=sp.csr_matrix((vals, (rows, cols)), shape=(n, n)),
        bq=sp.csr_matrix((bq_vals, (bq_rows, bq_cols)), shape=(n, z)),
        e=e,
        c=np.zeros(n),
        rec_weight=r[0] * air_share + r[1] * outer_share,
        rec_out=float(r[2]),
        rec_const=float(r[3]),
        layer_edges=layer_edges,
        meta=dict(meta or {}),
        centre_cells=centre_cells,
    )


def _window_sum(a: np.ndarray, h: int) -> np.ndarray:
    """Sums of `h` consecutive entries along axis 0: (N, ...) -> (N - h + 1, ...)."""
    c = np.concatenate([np.zeros_like(a[:1]), np.cumsum(a, axis=0)])
    return c[h:] - c[:-h]
