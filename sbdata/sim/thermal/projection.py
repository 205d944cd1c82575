"""The grid's backward-Euler system projected onto a few patterns: a reduced model with no fitted number.

The direct solve (`sbdata.sim.thermal.implicit`) with interior mass is, with its mass nodes as unknowns,

    M [T'; m'] = S [T; m] + [G_inf T_inf + D q; 0],

M = S + L symmetric positive definite (S the CVs' and mass nodes' storage C/dt, L the faces, the outside film
and the mass couplings), D spreading each zone's heat over its diffusers. A Galerkin projection onto the columns
of a basis V, [T; m] ~ V z, with z' from V^T M V z' = V^T S V z + V^T [G_inf T_inf + D q; 0], is a backward-Euler
step of a symmetric positive-definite system again, so it is stable by construction, and it keeps the grid's
storage, conductances and heat paths exactly within the span of V. The basis here: piecewise-constant nodes (the
zone network's cell nodes, `zone_model.cell_nodes`, and one mass node under each air node), every CV that is in
no node (interior walls) kept as its own unknown, and optionally per zone a few of the zone network's modes
(`zone_fit.residual_modes`: patterns with zero mean over every node) on the air and wall CVs and, separately, on
the mass under them. The state is z (K: a node's temperature, a mode's coefficient).

It runs where the zone network runs (`fidelity == "zone"`: same interface); `bench/zone_projection.py` measures
it against the grid.
"""

from __future__ import annotations

import json
import zipfile
import zlib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import scipy.sparse as sp
from scipy import ndimage
from scipy.sparse.linalg import splu

from sbdata.jsonfiles import write_atomic
from sbdata.sim.thermal.grid_model import GridModel
from sbdata.sim.thermal.zone_model import air_nodes, cell_nodes


@dataclass(frozen=True)
class ProjectedModel:
    """A Galerkin-projected direct solve: state z (B, r), one factored (r, r) solve a step.

    The reduced matrices step it; the basis and the full storage only project grid fields onto z, so a model
    read back from its file (`save`, `load`: its reset states are stored beside it) has them None."""

    system: sp.csr_matrix  # V^T M V (r, r), W/K
    storage: sp.csr_matrix  # V^T S V (r, r), W/K
    ambient: np.ndarray  # (r,) W/K to the outdoor air
    heat: sp.csr_matrix  # (r, Z): each zone's heat (W) onto the reduced unknowns
    zone_mean: sp.csr_matrix  # (Z, r): zone air means of a state
    rec: np.ndarray  # (r,) the air handler's return temperature (the zones' air mean) of a state
    uniform: np.ndarray  # (r,) the state of a uniform 1 K field (1 on the nodes, 0 on the modes)
    shape: tuple[int, int]
    basis: sp.csr_matrix | None = None  # V (N + N_m, r): the N CV unknowns, then the N_m mass nodes
    gather: sp.csr_matrix | None = None  # (N + N_m, H*W): a field's CVs and the mass under them at their CVs' K
    full_storage: sp.csr_matrix | None = None  # S (N + N_m, N + N_m) diagonal, W/K
    meta: dict = field(default_factory=dict)
    factor: object = field(init=False, repr=False, compare=False)  # scipy's SuperLU of `system`
    mass_factor: object = field(init=False, repr=False, compare=False)  # scipy's SuperLU of `storage`

    fidelity = "zone"

    def __post_init__(self) -> None:
        r = self.system.shape[0]
        if self.system.shape != (r, r) or self.storage.shape != (r, r) or self.ambient.shape != (r,):
            raise ValueError(f"projected model: the reduced matrices disagree on the size of the state ({r})")
        if (
            self.heat.shape[0] != r
            or self.zone_mean.shape != (self.heat.shape[1], r)
            or self.rec.shape != (r,)
            or self.uniform.shape != (r,)
        ):
            raise ValueError("projected model: its heat, zone-mean and return-air maps do not fit its state")
        object.__setattr__(self, "factor", splu(self.system.tocsc()))
        object.__setattr__(self, "mass_factor", splu(self.storage.tocsc()))

    def __getstate__(self) -> dict:
        """Pickled without its factors (SuperLU objects do not pickle); `__setstate__` factors it again."""
        return {k: v for k, v in self.__dict__.items() if k not in ("factor", "mass_factor")}

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        object.__setattr__(self, "factor", splu(self.system.tocsc()))
        object.__setattr__(self, "mass_factor", splu(self.storage.tocsc()))

    @property
    def n(self) -> int:
        return self.system.shape[0]

    @property
    def n_zones(self) -> int:
        return self.heat.shape[1]

    def field_to_nodes(self, field_k: np.ndarray) -> np.ndarray:
        """(B, r) storage-weighted projections of (B, H, W) or (H, W) fields, their mass at their CVs' K."""
        if self.basis is None:
            raise ValueError(
                "this projected model was read from its file, which keeps the reduced system but not the basis, "
                "so it cannot project a grid field (its reset states are stored beside it); build it with "
                "sbdata.sim.thermal.projection.project, or rerun `sbdata fit-zone SCENARIO --projected`"
            )
        f = np.asarray(field_k, np.float64).reshape(-1, self.shape[0] * self.shape[1])
        full = self.gather @ f.T
        return self.mass_factor.solve(np.ascontiguousarray(self.basis.T @ (self.full_storage @ full))).T

    def initial(self, value: float | np.ndarray, batch: int) -> np.ndarray:
        """(B, r) states from a uniform K value, (r,) / (B, r) states, or (H, W) / (B, H, W) fields."""
        v = np.asarray(value, np.float64)
        if v.ndim == 0:
            v = self.uniform * float(v)
        elif v.ndim >= 2 and v.shape[-2:] == self.shape:
            v = self.field_to_nodes(v)
        elif v.shape[-1] != self.n:
            raise ValueError(f"initial state must be a scalar, ({self.n},) or a {self.shape} field, got {v.shape}")
        x = np.array(np.broadcast_to(v, (batch, self.n)))
        if not np.all(np.isfinite(x)):
            raise ValueError("initial temperature must be finite (K)")
        return x

    def zone_means(self, x: np.ndarray) -> np.ndarray:
        """Mean air temperature of every zone (B, Z), K."""
        return np.asarray(self.zone_mean @ x.T).T

    def recirculation(self, x: np.ndarray, outside_k: np.ndarray) -> np.ndarray:
        """Air-handler return temperature (B,), K: the mean of all the zones' air cells."""
        return x @ self.rec

    def initial_mass(self, x: np.ndarray) -> None:
        """The mass is part of the state z."""
        return None

    def advance(
        self, x: np.ndarray, zone_q: np.ndarray, outside_k: np.ndarray, rngs: list | None = None
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """One backward-Euler step: (new states, zeros for Jacobi iterations, zeros for the last increment).

        Each building is solved on its own, so a building steps to the same bits alone or in a batch."""
        rhs = self.storage @ x.T + self.heat @ np.asarray(zone_q, np.float64).T + np.outer(self.ambient, outside_k)
        new = np.empty((x.shape[0], self.n))
        for b in range(x.shape[0]):
            new[b] = self.factor.solve(np.ascontiguousarray(rhs[:, b]))
        zeros = np.zeros(x.shape[0])
        return new, zeros, zeros

    def save(self, path: str | Path) -> None:
        """Write the reduced system (not the basis) to one `.npz`, atomically."""
        arrays = {"ambient": self.ambient, "rec": self.rec, "uniform": self.uniform, "shape": np.array(self.shape)}
        for name in ("system", "storage", "heat", "zone_mean"):
            m = getattr(self, name).tocsr()
            arrays |= {f"{name}_data": m.data, f"{name}_indices": m.indices, f"{name}_indptr": m.indptr,
                       f"{name}_shape": np.array(m.shape)}  # fmt: skip
        arrays["meta"] = np.array(json.dumps(self.meta, sort_keys=True))
        write_atomic(path, lambda f: np.savez_compressed(f, **arrays))

    @classmethod
    def load(cls, path: str | Path) -> ProjectedModel:
        """A model `save` wrote; a file that is not one raises ValueError naming it."""
        try:
            with np.load(path, allow_pickle=False) as d:
                mats = {
                    name: sp.csr_matrix(
                        (d[f"{name}_data"], d[f"{name}_indices"], d[f"{name}_indptr"]), shape=tuple(d[f"{name}_shape"])
                    )
                    for name in ("system", "storage", "heat", "zone_mean")
                }
                vectors = {name: d[name] for name in ("ambient", "rec", "uniform")}
                shape = tuple(int(v) for v in d["shape"])
                return cls(**mats, **vectors, shape=shape, meta=json.loads(str(d["meta"])))
        except (KeyError, OSError, ValueError, zlib.error, zipfile.BadZipFile) as exc:
            raise ValueError(f"{path} is not a projected zone model (sbdata fit-zone --projected): {exc}") from exc


def coupled_system(thermal: GridModel) -> tuple[sp.csr_matrix, np.ndarray, np.ndarray]:
    """The direct solve with its mass nodes as unknowns [T (N), m (N_m)]: (M, S diagonal, the CVs with mass)."""
    ig = thermal.implicit
    if ig is None or not thermal.physics.interior_mass:
        raise ValueError("the projection is of the direct solve with interior mass (the realistic profile)")
    if ig.n_radiant:
        raise ValueError("the projection takes no radiant nodes (Physics.interior_radiation)")
    if thermal.physics.recirculation_whole_grid:
        raise ValueError("the projection reads the return air as the zones' air mean, not recirculation_whole_grid's")
    n = ig.n
    with_mass = np.flatnonzero(ig.mass_storage > 0)
    faces = ig.matrix[:n, :n] - sp.diags(ig.storage + ig.mass_weight())  # faces and the outside film
    k = ig.mass_coupling[with_mass]
    pick = sp.csr_matrix((k, (np.arange(len(with_mass)), with_mass)), shape=(len(with_mass), n))
    m = sp.bmat(
        [[faces + sp.diags(ig.storage + ig.mass_coupling), -pick.T], [-pick, sp.diags(ig.mass_storage[with_mass] + k)]]
    ).tocsr()
    return m, np.concatenate([ig.storage, ig.mass_storage[with_mass]]), with_mass


WALLS = ("cvs", "pairs", "zones")


def node_basis(
    thermal: GridModel, with_mass: np.ndarray, modes: sp.csr_matrix | None = None, walls: str = "cvs"
) -> sp.csr_matrix:
    """V (N + N_m, r): the cell nodes, the CVs in no node (interior walls: one by one with `walls` "cvs"; one node
    per zone of the walls nearest its air with "zones"; with "pairs" one per zone and the zone nearest across
    the wall), a mass node under each air node, then with `modes` (Z * k, H*W) each mode on the air and wall CVs
    and each on the mass under them."""
    if walls not in WALLS:
        raise ValueError(f"unknown walls {walls!r}: allowed are {', '.join(WALLS)}")
    ig, fp = thermal.implicit, thermal.floorplan
    n = ig.n
    cell_node, zl = cell_nodes(fp)
    node = cell_node[ig.unknowns]
    free = np.flatnonzero(node < 0)
    column = node.copy()
    if walls == "cvs":
        wall_node, n_walls = np.arange(len(free)), len(free)
    else:  # the zone of the nearest air cell (and with "pairs" the nearest other zone's)
        cells = ig.unknowns[free]
        key = _nearest_zone(fp.zone_id, fp.zone_id < 0)[cells]
        if walls == "pairs":
            across = np.full(len(cells), -1)
            for zone in np.unique(key):
                mine = key == zone
                across[mine] = _nearest_zone(fp.zone_id, (fp.zone_id < 0) | (fp.zone_id == zone))[cells[mine]]
            key = key * fp.n_zones + across
        _, wall_node = np.unique(key, return_inverse=True)
        n_walls = int(wall_node.max()) + 1
    column[free] = len(zl) + wall_node
    mass_of = air_nodes(zl[:, 1])  # the air node of each mass node
    mass_index = np.full(len(zl), -1)
    mass_index[mass_of] = np.arange(len(mass_of))
    if np.any(node[with_mass] < 0) or np.any(mass_index[node[with_mass]] < 0):
        raise ValueError("a CV with interior mass lies in no air node")
    r = len(zl) + n_walls + len(mass_of)
    rows = np.concatenate([np.arange(n), n + np.arange(len(with_mass))])
    cols = np.concatenate([column, len(zl) + n_walls + mass_index[node[with_mass]]])
    basis = sp.csr_matrix((np.ones(len(rows)), (rows, cols)), shape=(n + len(with_mass), r))
    if modes is None:
        return basis
    on_cvs = modes[:, ig.unknowns].T.tocsr()
    return sp.hstack([basis, sp.bmat([[on_cvs, None], [None, on_cvs[with_mass]]])]).tocsr()


def _nearest_zone(zone_id: np.ndarray, background: np.ndarray) -> np.ndarray:
    """(H*W,) the zone of the nearest cell outside `background` (Euclidean), for every cell."""
    _, (rows, cols) = ndimage.distance_transform_edt(background, return_indices=True)
    return zone_id[rows, cols].reshape(-1)


def project(
    thermal: GridModel,
    basis: sp.csr_matrix | None = None,
    modes: sp.csr_matrix | None = None,
    walls: str = "cvs",
    meta: dict | None = None,
) -> ProjectedModel:
    """The direct solve of `thermal` projected on `basis` (default `node_basis` with `modes` and `walls`);
    `meta` (JSON) is kept with it."""
    m, s, with_mass = coupled_system(thermal)
    ig, fp = thermal.implicit, thermal.floorplan
    n, z = ig.n, fp.n_zones
    v = node_basis(thermal, with_mass, modes, walls) if basis is None else basis.tocsr()
    if v.shape[0] != n + len(with_mass):
        raise ValueError(f"the basis has {v.shape[0]} rows; the system has {n + len(with_mass)} unknowns")
    vt = v.T.tocsr()
    storage = sp.diags(s).tocsr()
    width = fp.shape[0] * fp.shape[1]
    index = np.full(width, -1)
    index[ig.unknowns] = np.arange(n)
    spread = sp.csr_matrix(
        (thermal.diffuser_share, (index[thermal.diffuser_cells], thermal.diffuser_zone)), shape=(n + len(with_mass), z)
    )
    zone = fp.zone_id.reshape(-1)[ig.unknowns]
    air = np.flatnonzero(zone >= 0)
    count = np.bincount(zone[air], minlength=z)
    zone_mean = sp.csr_matrix((1.0 / count[zone[air]], (zone[air], air)), shape=(z, n + len(with_mass))) @ v
    rec = np.zeros(n + len(with_mass))
    rec[air] = 1.0 / len(air)
    gather = sp.csr_matrix(
        (
            np.ones(n + len(with_mass)),
            (np.arange(n + len(with_mass)), np.concatenate([ig.unknowns, ig.unknowns[with_mass]])),
        ),
        shape=(n + len(with_mass), width),
    )
    ambient = np.concatenate([ig.ambient, np.zeros(len(with_mass))])
    reduced_storage = (vt @ storage @ v).tocsc()
    return ProjectedModel(
        system=(vt @ m @ v).tocsr(),
        storage=reduced_storage.tocsr(),
        ambient=vt @ ambient,
        heat=(vt @ spread).tocsr(),
        zone_mean=zone_mean.tocsr(),
        rec=v.T @ rec,
        uniform=splu(reduced_storage).solve(vt @ s),
        shape=fp.shape,
        basis=v,
        gather=gather,
        full_storage=storage,
        meta=dict(meta or {}),
    )
