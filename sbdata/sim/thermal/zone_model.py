"""`fidelity="zone"`: a reduced-order thermal network of a floor plan, fitted to its grid (sbdata.sim.zone_fit).

Each zone is split by distance from the exterior wall into up to three *nodes*: the air within
`layer_edges[0]` cells of an exterior wall, the air up to `layer_edges[1]` cells, and the core. A
node's temperature is the mean of its cells, so a grid field maps onto the nodes exactly and a zone's
mean is the cell-weighted mean of its nodes. One 300 s step is linear:

    x' = A x + Bq q + e T_inf + c,

with `A` sparse (a node couples to the nodes of its own zone and the means of neighbouring zones),
`q` each zone's VAV heat (W) and `T_inf` the outdoor temperature (K). The air handler's return
temperature (sbsim: the whole grid's mean, walls and outside cells included) is the linear readout
`w_rec . x + r_out T_inf + r_0`.

With interior mass (the realistic profile's floor slab: one mass node under every air CV of the grid), the
state carries one *mass node* per air node after the cell nodes (`MASS_LAYER`): the mean temperature of the
mass under that node's cells, coupled to its air node only. A grid field with no mass of its own gives its
mass nodes its air nodes' temperatures (as the grid starts its mass nodes at their CVs').

Optionally (`ZoneParams.modes`) the state also carries *modes*: per zone, the coefficients of the field's
within-node pattern on a few fixed spatial patterns (`zone_fit.residual_modes`, from grid snapshots). A
node mean says how much heat a node holds, not where in it; the modes carry where, which decides how
fast it reaches the walls and the neighbours. They follow the nodes in the state, with node weight 0.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import scipy.sparse as sp
from numba import prange
from scipy import ndimage

from sbdata.jsonfiles import write_atomic
from sbdata.sim.jit import batch_kernel, inline_kernel
from sbdata.sim.plan.floorplan import FloorPlan

LAYER_EDGES_CELLS = (5, 20)
WALL_LAYER = 3  # exterior wall behind the shell
SHELL_LAYER = 4  # exterior-wall cells touching outside space
CENTRE_LAYER = 5  # with `centre_cells`: core air farther than that from the zone's boundary
N_LAYERS = 6
MODE_LAYER = 6  # a mode of a zone's within-node pattern (`ZoneParams.modes`), after all the nodes
MASS_LAYER = 7  # the interior mass under an air node's cells (`Physics.interior_mass`), after the cell nodes
AIR_LAYERS = (0, 1, 2, CENTRE_LAYER)


@dataclass(frozen=True)
class ZoneParams:
    """Fitted parameters of a zone network; `save`/`load` write and read one `.npz`."""

    node_zone: np.ndarray  # (n,) zone of each node
    node_layer: np.ndarray  # (n,) 0 = nearest the exterior wall, 1 = next layer, 2 = core, 3-4 wall, 5 centre
    node_weight: np.ndarray  # (n,) share of its zone's air cells (0 for wall nodes)
    a: sp.csr_matrix  # (n, n)
    bq: sp.csr_matrix  # (n, Z) K per W
    e: np.ndarray  # (n,)
    c: np.ndarray  # (n,)
    rec_weight: np.ndarray  # (n,)
    rec_out: float
    rec_const: float
    layer_edges: tuple[int, int] = LAYER_EDGES_CELLS
    meta: dict = field(default_factory=dict)
    centre_cells: int = 0  # > 0: core air farther than this many cells from the zone's boundary is a node
    # (n_modes, H*W): each mode's weights over cells, rows orthonormal. Only projecting a grid field onto
    # the state needs it; a network saved without it (`save(modes_matrix=False)`) still steps its modes.
    modes: sp.csr_matrix | None = None

    def __post_init__(self) -> None:
        if self.modes is not None and self.modes.shape[0] != self.n_modes:
            raise ValueError(
                f"zone parameters: {self.modes.shape[0]} modes in the matrix, {self.n_modes} mode nodes in the state"
            )

    @property
    def n_nodes(self) -> int:
        return len(self.node_zone)

    @property
    def n_modes(self) -> int:
        return int(np.count_nonzero(self.node_layer == MODE_LAYER))

    @property
    def n_mass(self) -> int:
        return int(np.count_nonzero(self.node_layer == MASS_LAYER))

    def save(self, path: str | Path, modes_matrix: bool = True) -> None:
        """Write the network; modes_matrix=False leaves out the modes' cell weights (a shipped network's
        resets are stored states, so it steps without them; 15 MB for SB1 at 2 modes a zone)."""
        arrays = dict(
            node_zone=self.node_zone,
            node_layer=self.node_layer,
            node_weight=self.node_weight,
            a_data=self.a.data,
            a_indices=self.a.indices,
            a_indptr=self.a.indptr,
            bq_data=self.bq.data,
            bq_indices=self.bq.indices,
            bq_indptr=self.bq.indptr,
            n_zones=np.array(self.bq.shape[1]),
            e=self.e,
            c=self.c,
            rec_weight=self.rec_weight,
            rec=np.array([self.rec_out, self.rec_const]),
            layer_edges=np.array(self.layer_edges),
            meta=np.array(repr(self.meta)),
            centre_cells=np.array(self.centre_cells),
            **(
                {}
                if self.modes is None or not modes_matrix
                else {
                    "modes_data": self.modes.data,
                    "modes_indices": self.modes.indices,
                    "modes_indptr": self.modes.indptr,
                    "modes_shape": np.array(self.modes.shape),
                }
            ),
        )
        write_atomic(path, lambda f: np.savez_compressed(f, **arrays))

    @classmethod
    def load(cls, path: str | Path) -> ZoneParams:
        import ast

        with np.load(path, allow_pickle=False) as d:
            n = len(d["node_zone"])
            return cls(
                node_zone=d["node_zone"],
                node_layer=d["node_layer"],
                node_weight=d["node_weight"],
                a=sp.csr_matrix((d["a_data"], d["a_indices"], d["a_indptr"]), shape=(n, n)),
                bq=sp.csr_matrix((d["bq_data"], d["bq_indices"], d["bq_indptr"]), shape=(n, int(d["n_zones"]))),
                e=d["e"],
                c=d["c"],
                rec_weight=d["rec_weight"],
                rec_out=float(d["rec"][0]),
                rec_const=float(d["rec"][1]),
                layer_edges=tuple(int(v) for v in d["layer_edges"]),
                meta=ast.literal_eval(str(d["meta"])),
                centre_cells=int(d["centre_cells"]) if "centre_cells" in d else 0,
                modes=sp.csr_matrix(
                    (d["modes_data"], d["modes_indices"], d["modes_indptr"]),
                    shape=tuple(d["modes_shape"]),
                )
                if "modes_data" in d
                else None,
            )


def cell_nodes(
    fp: FloorPlan, layer_edges: tuple[int, int] = LAYER_EDGES_CELLS, centre_cells: int = 0
) -> tuple[np.ndarray, np.ndarray]:
    """Node index of every cell (flat (H*W,), -1 for cells in no node) and each node's (zone, layer), (n, 2).

    Layers 0, 1, 2 are a zone's air by distance from the exterior wall; layers 3 and 4 are the exterior
    wall next to it (`WALL_LAYER` inside, `SHELL_LAYER` touching outside space), where its heat leaks. With
    `centre_cells` > 0 the core's air more than that many cells from the zone's edge (its cells next to a
    cell outside it) is its own node
    (`CENTRE_LAYER`): a large zone's middle, which the heat crossing its walls reaches last. Nodes are
    numbered zone by zone, layers in order, skipping empty ones.
    """
    distance = ndimage.distance_transform_cdt(~fp.exterior_wall, metric="chessboard")
    layer = np.where(distance <= layer_edges[0], 0, np.where(distance <= layer_edges[1], 1, 2))
    zone = fp.zone_id
    if centre_cells > 0:
        # A zone's boundary: its cells with a neighbour (8-connected) outside it.
        labels = np.where(zone >= 0, zone, -1)
        edge = ndimage.grey_dilation(labels, size=(3, 3)) != ndimage.grey_erosion(labels, size=(3, 3))
        inside = ndimage.distance_transform_cdt(~edge, metric="chessboard")
        layer = np.where((layer == 2) & (inside > centre_cells), CENTRE_LAYER, layer)
    key = np.where(zone >= 0, zone * N_LAYERS + layer, -1)
    # Exterior-wall cells within 4 cells of a zone's air join that zone's wall nodes: the shell (next to
    # outside space) and the wall behind it.
    near = ndimage.grey_dilation(np.where(zone >= 0, zone, -1), size=(9, 9))
    wall = fp.exterior_wall & ~fp.exterior & (near >= 0)
    shell = ndimage.binary_dilation(fp.plan == 2, ndimage.generate_binary_structure(2, 1))
    wall_layer = np.where(shell, SHELL_LAYER, WALL_LAYER)
    key = np.where(wall, near * N_LAYERS + wall_layer, key).ravel()
    present = np.unique(key[key >= 0])
    lookup = np.full(fp.n_zones * N_LAYERS, -1)
    lookup[present] = np.arange(len(present))
    nodes = np.where(key >= 0, lookup[np.maximum(key, 0)], -1)
    return nodes, np.stack([present // N_LAYERS, present % N_LAYERS], axis=1)


def zone_adjacency(fp: FloorPlan, radius: int = 4) -> sp.csr_matrix:
    """Zones whose air cells lie within `radius` cells of each other (across a wall), symmetric bool (Z, Z)."""
    zone = fp.zone_id
    h, w = zone.shape
    pairs = set()
    for di in range(0, radius + 1):
        for dj in range(-radius, radius + 1):
            if di == 0 and dj <= 0:
                continue
            a = zone[: h - di, max(0, -dj) : w - max(0, dj)]
            b = zone[di:, max(0, dj) : w - max(0, -dj)]
            m = (a >= 0) & (b >= 0) & (a != b)
            if m.any():
                pairs.update(zip(a[m].tolist(), b[m].tolist(), strict=True))
    z = fp.n_zones
    if not pairs:
        return sp.csr_matrix((z, z), dtype=bool)
    i, j = np.array(sorted(pairs)).T
    m = sp.coo_matrix((np.ones(len(i), bool), (i, j)), shape=(z, z)).tocsr()
    return (m + m.T).astype(bool).tocsr()


@inline_kernel
def _csr_row_into(row, indptr, indices, data, x, i):
    """row (B,) = row i of a CSR matrix times x (cols, B), its terms summed from 0 in stored order.

    The terms go in passes of 8, 4 and 1 over the batch, each a chain of adds in stored order: the same
    sum as one term a pass, with fewer loads and stores of `row`.
    """
    jj, end, nb = indptr[i], indptr[i + 1], row.shape[0]
    if x.shape[1] == 1:  # one building: a scalar loop, the same sum
        s = 0.0
        for j in range(jj, end):
            s += data[j] * x[indices[j], 0]
        row[0] = s
        return
    for b in range(nb):
        row[b] = 0.0
    while jj + 8 <= end:
        a0, a1, a2, a3 = data[jj], data[jj + 1], data[jj + 2], data[jj + 3]
        a4, a5, a6, a7 = data[jj + 4], data[jj + 5], data[jj + 6], data[jj + 7]
        x0, x1, x2, x3 = x[indices[jj]], x[indices[jj + 1]], x[indices[jj + 2]], x[indices[jj + 3]]
        x4, x5, x6, x7 = x[indices[jj + 4]], x[indices[jj + 5]], x[indices[jj + 6]], x[indices[jj + 7]]
        for b in range(nb):
            v = row[b] + a0 * x0[b] + a1 * x1[b] + a2 * x2[b] + a3 * x3[b]
            row[b] = v + a4 * x4[b] + a5 * x5[b] + a6 * x6[b] + a7 * x7[b]
        jj += 8
    while jj + 4 <= end:
        a0, a1, a2, a3 = data[jj], data[jj + 1], data[jj + 2], data[jj + 3]
        x0, x1, x2, x3 = x[indices[jj]], x[indices[jj + 1]], x[indices[jj + 2]], x[indices[jj + 3]]
        for b in range(nb):
            row[b] = row[b] + a0 * x0[b] + a1 * x1[b] + a2 * x2[b] + a3 * x3[b]
        jj += 4
    while jj < end:
        a, xj = data[jj], x[indices[jj]]
        for b in range(nb):
            row[b] += a * xj[b]
        jj += 1


@batch_kernel
def csr_times(indptr, indices, data, x):
    """(rows, B) product of a CSR matrix with x (cols, B); each output sums its row's terms in stored order."""
    out = np.empty((indptr.shape[0] - 1, x.shape[1]))
    for i in prange(out.shape[0]):
        _csr_row_into(out[i], indptr, indices, data, x, i)
    return out


@batch_kernel
def advance_nodes(indptr, indices, data, x, gain, node_zone, e, c, zone_q, outside_k, with_constant):
    """x' = A x + gain q[zone] + e T_inf (+ c) of nodes x (n, B) with zone heat q (Z, B); (n, B) K."""
    new = np.empty((indptr.shape[0] - 1, x.shape[1]))
    if x.shape[1] == 1:  # one building: scalar loops, the same sums (no row views: each costs a refcount)
        for i in range(new.shape[0]):
            v = 0.0
            for jj in range(indptr[i], indptr[i + 1]):
                v += data[jj] * x[indices[jj], 0]
            if gain[i] != 0.0:
                v += gain[i] * zone_q[node_zone[i], 0]
            v += e[i] * outside_k[0]
            if with_constant:
                v += c[i]
            new[i, 0] = v
        return new
    for i in prange(new.shape[0]):
        row = new[i]
        _csr_row_into(row, indptr, indices, data, x, i)
        g, ei = gain[i], e[i]
        qz = zone_q[node_zone[i]]
        if g != 0.0:
            for b in range(row.shape[0]):
                row[b] = row[b] + g * qz[b] + ei * outside_k[b]
        else:
            for b in range(row.shape[0]):
                row[b] += ei * outside_k[b]
        if with_constant:
            ci = c[i]
            for b in range(row.shape[0]):
                row[b] += ci
    return new


def node_means(cell_node: np.ndarray, n_nodes: int, temp: np.ndarray) -> np.ndarray:
    """(B, n) node temperatures (K) of grids (B, H, W) or (B, H*W): each node's cell mean."""
    inside = cell_node >= 0
    idx = cell_node[inside]
    counts = np.bincount(idx, minlength=n_nodes)
    flat = temp.reshape(temp.shape[0], -1)
    return np.stack([np.bincount(idx, weights=row[inside], minlength=n_nodes) / counts for row in flat])


def air_nodes(node_layer: np.ndarray) -> np.ndarray:
    """Indices of the air nodes among cell nodes' layers: the nodes that have a mass node, in its order."""
    return np.flatnonzero(np.isin(node_layer, AIR_LAYERS))


def fields_to_state(
    cell_node: np.ndarray,
    n_nodes: int,
    modes: sp.csr_matrix | None,
    fields: np.ndarray,
    mass_fields: np.ndarray | None = None,
    node_layer: np.ndarray | None = None,
) -> np.ndarray:
    """(B, n) states of fields (B, H*W): each node's cell mean (K), then with `mass_fields` (B, H*W: the mass
    temperature under each air cell, K) each air node's mass mean (`node_layer` of the cell nodes says which are
    air), then each mode's projection (K)."""
    means = node_means(cell_node, n_nodes, fields)
    if mass_fields is not None:
        means = np.hstack([means, node_means(cell_node, n_nodes, mass_fields)[:, air_nodes(node_layer)]])
    return means if modes is None else np.hstack([means, (modes @ fields.T.astype(np.float64)).T])


@dataclass(frozen=True)
class ZoneModel:
    """The zone fidelity of one floor plan: `ZoneParams` plus the cell-to-node map for grid fields."""

    params: ZoneParams
    cell_node: np.ndarray  # (H*W,) node of each air cell, -1 elsewhere
    shape: tuple[int, int]
    n_zones: int
    zone_mean: sp.csr_matrix  # (Z, n): zone means = zone_mean @ x
    rec: sp.csr_matrix  # (1, n): return-air weights
    heat_gain: np.ndarray  # (n,) K per W of the node's zone heat (0 for nodes without)

    fidelity = "zone"

    @property
    def n(self) -> int:
        """Values in the state (nodes, mass nodes, modes)."""
        return self.params.n_nodes

    @classmethod
    def from_params(cls, params: ZoneParams, fp: FloorPlan) -> ZoneModel:
        nodes, zl = cell_nodes(fp, params.layer_edges, params.centre_cells)
        n_cell_nodes = params.n_nodes - params.n_modes - params.n_mass
        mass = air_nodes(zl[:, 1]) if params.n_mass else np.zeros(0, int)
        if (
            len(zl) != n_cell_nodes
            or not (
                np.array_equal(zl[:, 0], params.node_zone[:n_cell_nodes])
                and np.array_equal(zl[:, 1], params.node_layer[:n_cell_nodes])
            )
            or not np.array_equal(params.node_zone[n_cell_nodes : n_cell_nodes + len(mass)], zl[mass, 0])
            or not np.all(params.node_layer[n_cell_nodes : n_cell_nodes + len(mass)] == MASS_LAYER)
            or not np.all(params.node_layer[n_cell_nodes + len(mass) :] == MODE_LAYER)
            or (params.modes is not None and params.modes.shape[1] != fp.shape[0] * fp.shape[1])
        ):
            raise ValueError(
                f"zone parameters do not fit this floor plan: they have {params.n_nodes} nodes, the plan "
                f"gives {len(zl)} ({fp.n_zones} zones); fit them for this plan with sbdata.sim.zone_fit"
            )
        z = fp.n_zones
        air = params.node_weight > 0
        nodes_ = np.flatnonzero(air)
        mean = sp.csr_matrix((params.node_weight[air], (params.node_zone[air], nodes_)), shape=(z, params.n_nodes))
        bq = params.bq.tocsr()
        if np.any(np.diff(bq.indptr) > 1) or not np.array_equal(bq.indices, params.node_zone[np.diff(bq.indptr) > 0]):
            raise ValueError("zone parameters: each node must take heat from its own zone only")
        gain = np.zeros(params.n_nodes)
        gain[np.diff(bq.indptr) > 0] = bq.data
        return cls(
            params=params,
            cell_node=nodes,
            shape=fp.shape,
            n_zones=z,
            zone_mean=mean,
            rec=sp.csr_matrix(params.rec_weight[None, :]),
            heat_gain=gain,
        )

    def field_to_nodes(self, field_k: np.ndarray) -> np.ndarray:
        """The state (B, n) of grid fields (B, H, W) or (H, W): each node's cell mean (K), then any mass nodes (the
        field's air nodes' means: mass at its air's temperature), then the modes' coefficients (K, projections of
        the field on them)."""
        p = self.params
        if p.n_modes and p.modes is None:
            raise ValueError(
                f"this zone network carries {p.n_modes} modes but was saved without their cell weights, so it "
                "cannot project a grid field onto its state (its reset states are stored with it); refit it "
                "with `sbdata fit-zone --modes N --work DIR` to project fields (the weights stay in DIR)"
            )
        f = np.asarray(field_k, np.float64).reshape(-1, self.shape[0] * self.shape[1])
        n_cell = p.n_nodes - p.n_modes - p.n_mass
        mass = f if p.n_mass else None  # the mass under each air cell at its air's temperature
        return fields_to_state(self.cell_node, n_cell, p.modes, f, mass, p.node_layer[:n_cell])

    def initial(self, value: float | np.ndarray, batch: int) -> np.ndarray:
        """(B, n) states from a uniform K value (no pattern: modes 0), (n,) / (B, n) states (nodes, then any
        modes), or (H, W) / (B, H, W) fields."""
        v = np.asarray(value, np.float64)
        n = self.params.n_nodes
        if v.ndim >= 2 and v.shape[-2:] == self.shape:
            v = self.field_to_nodes(v)
        elif v.ndim == 0 and self.params.n_modes:  # a uniform field: no pattern within its nodes
            v = np.concatenate([np.full(n - self.params.n_modes, float(v)), np.zeros(self.params.n_modes)])
        elif not (v.ndim == 0 or v.shape[-1] == n):
            raise ValueError(
                f"initial temperature for the zone fidelity must be a scalar, ({n},) nodes or a "
                f"{self.shape} field, got shape {v.shape}"
            )
        x = np.asfortranarray(np.broadcast_to(v, (batch, n)))
        if not np.all(np.isfinite(x)):
            raise ValueError("initial temperature must be finite (K)")
        return x

    # The state is kept as an F-ordered (B, n) array, i.e. a C-ordered (n, B) one transposed, so the
    # sparse products below run over contiguous batch rows. Sparse products sum each row's terms in one
    # fixed order whatever the batch size, so a building steps identically alone or in a batch (dense
    # BLAS products do not promise that).

    def zone_means(self, x: np.ndarray) -> np.ndarray:
        """Mean air temperature of every zone (B, Z), K."""
        m = self.zone_mean
        return np.ascontiguousarray(csr_times(x.shape[0])(m.indptr, m.indices, m.data, np.ascontiguousarray(x.T)).T)

    def recirculation(self, x: np.ndarray, outside_k: np.ndarray) -> np.ndarray:
        """Air-handler return temperature (B,), K."""
        p, r = self.params, self.rec
        mean = csr_times.serial(r.indptr, r.indices, r.data, np.ascontiguousarray(x.T))[0]  # one row: no threads
        return mean + p.rec_out * outside_k + p.rec_const

    def initial_mass(self, x: np.ndarray) -> None:
        """The zone network carries no separate mass state (its nodes are its whole state)."""
        return None

    def advance(
        self, x: np.ndarray, zone_q: np.ndarray, outside_k: np.ndarray, rngs: list | None = None
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """One step: (new nodes, zeros for Jacobi iterations, zeros for the last increment)."""
        p = self.params
        new = advance_nodes(x.shape[0])(
            p.a.indptr, p.a.indices, p.a.data, np.ascontiguousarray(x.T), self.heat_gain, p.node_zone, p.e, p.c,
            np.ascontiguousarray(zone_q.T), outside_k, bool(p.c.any()),
        )  # fmt: skip
        zeros = np.zeros(x.shape[0])
        return new.T, zeros, zeros
