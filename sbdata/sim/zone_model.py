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
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import scipy.sparse as sp
from scipy import ndimage

from sbdata.sim.floorplan import FloorPlan

LAYER_EDGES_CELLS = (5, 20)


@dataclass(frozen=True)
class ZoneParams:
    """Fitted parameters of a zone network; `save`/`load` write and read one `.npz`."""

    node_zone: np.ndarray  # (n,) zone of each node
    node_layer: np.ndarray  # (n,) 0 = nearest the exterior wall, 1 = next layer, 2 = core
    node_weight: np.ndarray  # (n,) share of its zone's air cells
    a: sp.csr_matrix  # (n, n)
    bq: sp.csr_matrix  # (n, Z) K per W
    e: np.ndarray  # (n,)
    c: np.ndarray  # (n,)
    rec_weight: np.ndarray  # (n,)
    rec_out: float
    rec_const: float
    layer_edges: tuple[int, int] = LAYER_EDGES_CELLS
    meta: dict = field(default_factory=dict)

    @property
    def n_nodes(self) -> int:
        return len(self.node_zone)

    def save(self, path: str | Path) -> None:
        np.savez_compressed(
            path,
            node_zone=self.node_zone,
            node_layer=self.node_layer,
            node_weight=self.node_weight,
            a=self.a.toarray(),
            bq=self.bq.toarray(),
            e=self.e,
            c=self.c,
            rec_weight=self.rec_weight,
            rec=np.array([self.rec_out, self.rec_const]),
            layer_edges=np.array(self.layer_edges),
            meta=np.array(repr(self.meta)),
        )

    @classmethod
    def load(cls, path: str | Path) -> ZoneParams:
        import ast

        with np.load(path, allow_pickle=False) as d:
            return cls(
                node_zone=d["node_zone"],
                node_layer=d["node_layer"],
                node_weight=d["node_weight"],
                a=sp.csr_matrix(d["a"]),
                bq=sp.csr_matrix(d["bq"]),
                e=d["e"],
                c=d["c"],
                rec_weight=d["rec_weight"],
                rec_out=float(d["rec"][0]),
                rec_const=float(d["rec"][1]),
                layer_edges=tuple(int(v) for v in d["layer_edges"]),
                meta=ast.literal_eval(str(d["meta"])),
            )


def cell_nodes(fp: FloorPlan, layer_edges: tuple[int, int] = LAYER_EDGES_CELLS) -> tuple[np.ndarray, np.ndarray]:
    """Node index of every air cell (flat (H*W,), -1 elsewhere) and each node's (zone, layer), (n, 2).

    Nodes are numbered zone by zone, layers 0, 1, 2 in order, skipping empty ones.
    """
    distance = ndimage.distance_transform_cdt(~fp.exterior_wall, metric="chessboard")
    layer = np.where(distance <= layer_edges[0], 0, np.where(distance <= layer_edges[1], 1, 2))
    zone = fp.zone_id
    air = zone >= 0
    key = np.where(air, zone * 3 + layer, -1).ravel()
    present = np.unique(key[key >= 0])
    lookup = np.full(fp.n_zones * 3, -1)
    lookup[present] = np.arange(len(present))
    nodes = np.where(key >= 0, lookup[np.maximum(key, 0)], -1)
    return nodes, np.stack([present // 3, present % 3], axis=1)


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


@dataclass(frozen=True)
class ZoneModel:
    """The zone fidelity of one floor plan: `ZoneParams` plus the cell-to-node map for grid fields."""

    params: ZoneParams
    cell_node: np.ndarray  # (H*W,) node of each air cell, -1 elsewhere
    shape: tuple[int, int]
    n_zones: int
    a_t: np.ndarray  # dense A^T for small batches
    bq_t: np.ndarray  # dense Bq^T
    zone_mean: np.ndarray  # (n, Z): x @ zone_mean = zone means

    fidelity = "zone"

    @classmethod
    def from_params(cls, params: ZoneParams, fp: FloorPlan) -> ZoneModel:
        nodes, zl = cell_nodes(fp, params.layer_edges)
        if len(zl) != params.n_nodes or not (
            np.array_equal(zl[:, 0], params.node_zone) and np.array_equal(zl[:, 1], params.node_layer)
        ):
            raise ValueError(
                f"zone parameters do not fit this floor plan: they have {params.n_nodes} nodes, the plan "
                f"gives {len(zl)} ({fp.n_zones} zones); fit them for this plan with sbdata.sim.zone_fit"
            )
        z = fp.n_zones
        mean = np.zeros((params.n_nodes, z))
        mean[np.arange(params.n_nodes), params.node_zone] = params.node_weight
        return cls(
            params=params,
            cell_node=nodes,
            shape=fp.shape,
            n_zones=z,
            a_t=params.a.toarray().T.copy(),
            bq_t=params.bq.toarray().T.copy(),
            zone_mean=mean,
        )

    def field_to_nodes(self, field_k: np.ndarray) -> np.ndarray:
        """Node temperatures (B, n) of grid fields (B, H, W) or (H, W): each node's cell mean."""
        f = np.asarray(field_k, np.float64).reshape(-1, self.shape[0] * self.shape[1])
        air = self.cell_node >= 0
        n = self.params.n_nodes
        counts = np.bincount(self.cell_node[air], minlength=n)
        return np.stack([np.bincount(self.cell_node[air], weights=row[air], minlength=n) / counts for row in f])

    def initial(self, value: float | np.ndarray, batch: int) -> np.ndarray:
        """(B, n) node temperatures from a uniform K value, (n,) / (B, n) nodes, or (H, W) / (B, H, W) fields."""
        v = np.asarray(value, np.float64)
        n = self.params.n_nodes
        if v.ndim >= 2 and v.shape[-2:] == self.shape:
            v = self.field_to_nodes(v)
        elif not (v.ndim == 0 or v.shape[-1] == n):
            raise ValueError(
                f"initial temperature for the zone fidelity must be a scalar, ({n},) nodes or a "
                f"{self.shape} field, got shape {v.shape}"
            )
        x = np.broadcast_to(v, (batch, n)).copy()
        if not np.all(np.isfinite(x)):
            raise ValueError("initial temperature must be finite (K)")
        return x

    def zone_means(self, x: np.ndarray) -> np.ndarray:
        """Mean air temperature of every zone (B, Z), K."""
        return x @ self.zone_mean

    def recirculation(self, x: np.ndarray, outside_k: np.ndarray) -> np.ndarray:
        """Air-handler return temperature (B,), K."""
        p = self.params
        return x @ p.rec_weight + p.rec_out * outside_k + p.rec_const

    def advance(
        self, x: np.ndarray, zone_q: np.ndarray, outside_k: np.ndarray, rngs: list | None = None
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """One step: (new nodes, zeros for Jacobi iterations, zeros for the last increment)."""
        p = self.params
        if x.shape[0] >= 64:
            new = (p.a @ x.T).T + (p.bq @ zone_q.T).T
        else:
            new = x @ self.a_t + zone_q @ self.bq_t
        new += outside_k[:, None] * p.e + p.c
        zeros = np.zeros(x.shape[0])
        return new, zeros, zeros
