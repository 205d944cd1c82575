"""`fidelity="grid"`: the sbsim-faithful control-volume grid as the simulator's thermal model.

The state of one building is its (H, W) float32 temperature grid. A step injects each zone's VAV
heat at its diffusers, runs sbsim's Jacobi solve against the outdoor temperature and then the
within-room shuffle (spec §2.4, §2.6). With `Physics.solver == "direct"` the solve is the exact implicit
step of `sbdata.sim.thermal.implicit` instead, on a float64 grid, with the interior-mass nodes (B, N) as a
second part of the state when `Physics.interior_mass` (`initial_mass`, `advance_with_mass`). The Jacobi
solve, the shuffle and the means run compiled (`sbdata.sim.thermal.grid_kernels`); `GridModel.reference()`
is the same model on the numpy reference code of each, the same bits at a fraction of the speed (for the
tests and `bench/sim_speed.py`).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from sbdata.sim.config import BuildingConfig
from sbdata.sim.physics import Physics
from sbdata.sim.plan.floorplan import FloorPlan
from sbdata.sim.thermal import grid_kernels as gk
from sbdata.sim.thermal.grid import ThermalGrid, build_thermal_grid, jacobi_solve, jacobi_solve_reference
from sbdata.sim.thermal.implicit import ImplicitGrid, build_implicit_grid, implicit_step
from sbdata.sim.thermal.shuffle import ShuffleTable, build_shuffle_table, shuffle_room_air, shuffle_room_air_reference


@dataclass(frozen=True)
class GridModel:
    """The grid, its shuffle table, and the lookups from cells to zones and diffusers."""

    floorplan: FloorPlan
    grid: ThermalGrid
    shuffle: ShuffleTable | None
    physics: Physics
    air_cells: np.ndarray  # flat indices of air cells, sorted by zone (row-major within a zone)
    zone_starts: np.ndarray
    zone_counts: np.ndarray
    diffuser_cells: np.ndarray
    diffuser_zone: np.ndarray
    diffuser_share: np.ndarray
    compiled: bool = True  # False: the numpy reference code (same bits, slower)
    implicit: ImplicitGrid | None = None  # the factored exact step (Physics.solver == "direct")

    fidelity = "grid"

    def reference(self) -> GridModel:
        """This model on the numpy reference solve, shuffle and means."""
        return dataclasses.replace(self, compiled=False)

    @property
    def n_zones(self) -> int:
        return self.floorplan.n_zones

    def initial(self, value: float | np.ndarray, batch: int) -> np.ndarray:
        """(B, H, W) grids (float32; float64 for the direct solve) from a uniform K value, an (H, W) field or a
        (B, H, W) batch."""
        dtype = np.float64 if self.implicit is not None else np.float32
        temp = np.broadcast_to(np.asarray(value, dtype), (batch, *self.floorplan.shape)).copy()
        if not np.all(np.isfinite(temp)):
            raise ValueError("initial temperature must be finite (K)")
        return temp

    def initial_mass(self, temp: np.ndarray) -> np.ndarray | None:
        """The interior-mass nodes at reset, (B, N) K: each at its own CV's temperature (as upstream sbsim starts
        them); None where the physics has no interior mass."""
        if self.implicit is None or not self.physics.interior_mass:
            return None
        return np.array(temp.reshape(temp.shape[0], -1)[:, self.implicit.unknowns], np.float64)

    def zone_means(self, temp: np.ndarray) -> np.ndarray:
        """Mean air temperature of every zone (B, Z), K: float32 means in row-major cell order, as sbsim's."""
        flat = temp.reshape(temp.shape[0], -1)
        if not self.compiled or flat.dtype != np.float32:  # the kernel sums float32, as numpy does for float32
            cells = flat[:, self.air_cells]
            spans = list(zip(self.zone_starts, self.zone_starts + self.zone_counts, strict=True))
            return np.array([[row[s:e].mean() for s, e in spans] for row in cells], np.float64)
        out = np.empty((flat.shape[0], self.n_zones))
        gk.group_means(flat.shape[0])(flat, self.air_cells, self.zone_starts, self.zone_counts, out)
        return out

    def recirculation(self, temp: np.ndarray, outside_k: np.ndarray) -> np.ndarray:
        """Air-handler return temperature (B,), K: the whole grid's mean (sbsim) or the zones' air mean."""
        flat = temp.reshape(temp.shape[0], -1)
        if not self.physics.recirculation_whole_grid:
            # numpy's mean as it always was: the gathered (B, N) array is column-major for B > 1, so numpy sums
            # it cell after cell there, and pairwise for B = 1 (the float32 rounding depends on the batch).
            return flat[:, self.air_cells].mean(axis=1).astype(np.float64)
        if not self.compiled or flat.dtype != np.float32:
            return flat.mean(axis=1).astype(np.float64)
        out = np.empty(flat.shape[0])
        gk.row_means(flat.shape[0])(flat, out)
        return out

    def advance(
        self, temp: np.ndarray, zone_q: np.ndarray, outside_k: np.ndarray, rngs: list[np.random.Generator]
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """One 300 s step with `zone_q` W per zone: (new grids, Jacobi iterations (B,), last max increment (B,));
        the direct solve reports 0 iterations and 0 K."""
        if self.implicit is not None:
            no_mass = np.zeros((temp.shape[0], self.implicit.n))
            new, _, iterations, last = self.advance_with_mass(temp, no_mass, zone_q, outside_k, rngs)
            return new, iterations, last
        q = np.zeros((temp.shape[0], temp.shape[1] * temp.shape[2]), np.float32)
        q[:, self.diffuser_cells] = (zone_q[:, self.diffuser_zone] * self.diffuser_share).astype(np.float32)
        ph = self.physics
        solve, shuffle = jacobi_solve, shuffle_room_air
        if not self.compiled:
            solve, shuffle = jacobi_solve_reference, shuffle_room_air_reference
        new, iterations, last = solve(
            self.grid, temp, q.reshape(temp.shape), outside_k, ph.convergence_tolerance_k, ph.iteration_limit
        )
        if self.shuffle is not None:
            for b in range(new.shape[0]):
                shuffle(new[b].reshape(-1), self.shuffle, ph.shuffle_probability, rngs[b])
        return new, iterations, last

    def advance_with_mass(
        self,
        temp: np.ndarray,
        mass: np.ndarray,
        zone_q: np.ndarray,
        outside_k: np.ndarray,
        rngs: list[np.random.Generator],
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The direct solve's step with the mass nodes (B, N) K: (new grids, new mass nodes, zeros, zeros)."""
        q = np.zeros((temp.shape[0], temp.shape[1] * temp.shape[2]))
        q[:, self.diffuser_cells] = zone_q[:, self.diffuser_zone] * self.diffuser_share
        new, new_mass = implicit_step(self.implicit, temp, mass, q.reshape(temp.shape), outside_k)
        if self.shuffle is not None:
            shuffle = shuffle_room_air if self.compiled else shuffle_room_air_reference
            for b in range(new.shape[0]):
                shuffle(new[b].reshape(-1), self.shuffle, self.physics.shuffle_probability, rngs[b])
        zeros = np.zeros(temp.shape[0])
        return new, new_mass, zeros.astype(np.int32), zeros

    def set_zone_means(self, temp: np.ndarray, target_k: np.ndarray) -> None:
        """Shift each zone's air cells in place so that its mean is `target_k` (B, Z)."""
        offset = (target_k - self.zone_means(temp)).astype(temp.dtype)
        zone_of_cell = self.floorplan.zone_id.ravel()[self.air_cells]
        flat = temp.reshape(temp.shape[0], -1)
        flat[:, self.air_cells] += offset[:, zone_of_cell]


def build_grid_model(fp: FloorPlan, config: BuildingConfig, physics: Physics) -> GridModel:
    """The grid fidelity of floor plan `fp` (with the factored exact step when `physics.solver == "direct"`)."""
    zone_flat = fp.zone_id.ravel()
    air = np.flatnonzero(zone_flat >= 0)
    air = air[np.argsort(zone_flat[air], kind="stable")]
    counts = np.bincount(zone_flat[air], minlength=fp.n_zones)
    diff = np.flatnonzero(fp.diffuser_weight.ravel() > 0)
    return GridModel(
        floorplan=fp,
        grid=build_thermal_grid(fp, config, physics),
        shuffle=build_shuffle_table(fp, physics.shuffle_distance) if physics.shuffle_probability > 0 else None,
        physics=physics,
        air_cells=air,
        zone_starts=np.concatenate([[0], np.cumsum(counts)[:-1]]),
        zone_counts=counts,
        diffuser_cells=diff,
        diffuser_zone=zone_flat[diff],
        diffuser_share=fp.diffuser_weight.ravel()[diff],
        implicit=None
        if physics.solver != "direct"
        else build_implicit_grid(
            fp,
            config,
            config.interior_mass if physics.interior_mass else None,
            "series" if physics.series_faces else "owner",
            physics.interior_radiation,
        ),
    )
