"""The control-volume thermal grid and sbsim's TF Jacobi solve (spec §2.2–§2.4), batched over B.

Everything is float32, in the same operation order as sbsim's `TFSimulator`, so that iteration
counts and temperatures match it. One implicit step of `time_step_s` is solved by Jacobi
iteration from the previous grid until the largest increment is <= `tolerance` K (or `limit`
iterations); exterior CVs are reset to the outdoor temperature after every iteration.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sbdata.sim.config import BuildingConfig
from sbdata.sim.floorplan import FloorPlan
from sbdata.sim.physics import Physics

F32 = np.float32


@dataclass(frozen=True)
class ThermalGrid:
    """Per-CV float32 coefficients of the Jacobi update. Arrays are (H, W)."""

    k_left_u: np.ndarray  # W/m2/K: k_left / u
    k_right_u: np.ndarray
    k_bottom_v: np.ndarray
    k_top_v: np.ndarray
    vz: np.ndarray  # m2: v * z
    uz: np.ndarray
    h_horizontal: np.ndarray  # W/m2/K: convection on the exposed left or right face (at most one)
    h_vertical: np.ndarray  # exposed top or bottom face
    capacity: np.ndarray  # rho * u * v * c_p * z * c_p (or c_p once), J/K * c_p, before dividing by dt
    time_step: np.float32
    exterior: np.ndarray  # bool
    mirrored: bool
    denominator: np.ndarray  # Den of spec §2.4 (W/K), summed in sbsim's order


def build_thermal_grid(fp: FloorPlan, cfg: BuildingConfig, physics: Physics) -> ThermalGrid:
    """Coefficients of sbsim's TF solver for `fp` (materials per CV, half-size boundary CVs)."""
    shape = fp.shape
    k = np.full(shape, cfg.air.conductivity, F32)
    rho = np.full(shape, cfg.air.density, F32)
    cp = np.full(shape, cfg.air.heat_capacity, F32)
    wall = cfg.interior_wall
    w_rho, w_cp = (
        (wall.heat_capacity, wall.density)
        if physics.swapped_interior_wall_properties
        else (
            wall.density,
            wall.heat_capacity,
        )
    )
    k[fp.interior_wall], rho[fp.interior_wall], cp[fp.interior_wall] = wall.conductivity, w_rho, w_cp
    ext = cfg.exterior_wall
    k[fp.exterior_wall], rho[fp.exterior_wall], cp[fp.exterior_wall] = (
        ext.conductivity,
        ext.density,
        ext.heat_capacity,
    )

    dx = F32(cfg.cell_size_m)
    half = F32(cfg.cell_size_m * 0.5)
    u = np.where(fp.exposed_left | fp.exposed_right, half, dx).astype(F32)
    v = np.where(fp.exposed_top | fp.exposed_bottom, half, dx).astype(F32)
    z = F32(cfg.floor_height_m)
    h = F32(cfg.convection_coefficient)
    zero = F32(0.0)

    k_left = np.where(fp.exposed_left, zero, k)
    k_right = np.where(fp.exposed_right, zero, k)
    k_top = np.where(fp.exposed_top, zero, k)
    k_bottom = np.where(fp.exposed_bottom, zero, k)
    capacity = rho * u * v * cp * z
    if physics.cp_squared_capacity:
        capacity = capacity * cp
    capacity = capacity.astype(F32)
    time_step = F32(cfg.time_step_s)
    k_left_u, k_right_u, k_bottom_v, k_top_v = k_left / u, k_right / u, k_bottom / v, k_top / v
    vz, uz = z * v, z * u
    h_horizontal = np.where(fp.exposed_left | fp.exposed_right, h, zero)
    h_vertical = np.where(fp.exposed_top | fp.exposed_bottom, h, zero)
    denominator = (
        vz * (k_left_u + k_right_u + h_horizontal) + uz * (k_bottom_v + k_top_v + h_vertical) + capacity / time_step
    )
    return ThermalGrid(
        k_left_u=k_left_u,
        k_right_u=k_right_u,
        k_bottom_v=k_bottom_v,
        k_top_v=k_top_v,
        vz=vz,
        uz=uz,
        h_horizontal=h_horizontal,
        h_vertical=h_vertical,
        capacity=capacity,
        time_step=time_step,
        exterior=fp.exterior,
        mirrored=physics.mirrored_horizontal_neighbours,
        denominator=denominator,
    )


def jacobi_solve(
    grid: ThermalGrid,
    temp: np.ndarray,
    input_q: np.ndarray,
    t_inf: np.ndarray,
    tolerance: float,
    limit: int,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One implicit time step for a batch.

    temp: (B, H, W) float32 grid at the start of the step (K); input_q: (B, H, W) float32 heat (W);
    t_inf: (B,) outdoor temperature (K). Returns the new grid, the iterations used (B,) and the
    last iteration's max |increment| (B,), each building iterating until its own convergence.
    """
    b, h, w = temp.shape
    t_inf = np.asarray(t_inf, F32).reshape(b)
    t_col = t_inf[:, None, None]
    denom = grid.denominator
    stored = grid.capacity * temp / grid.time_step  # nt3, fixed during the step
    conv_h = grid.h_horizontal * t_col
    conv_v = grid.h_vertical * t_col
    exterior = np.broadcast_to(grid.exterior, temp.shape)
    # Two padded buffers (border = T_inf, as sbsim pads its shifts); neighbours are views.
    bufs = [np.empty((b, h + 2, w + 2), F32) for _ in range(2)]
    for buf in bufs:
        buf[:] = t_col
    bufs[0][:, 1:-1, 1:-1] = temp
    acc, tmp, delta = (np.empty(temp.shape, F32) for _ in range(3))
    iterations = np.zeros(b, np.int32)
    last_delta = np.zeros(b, np.float64)
    out = temp.copy()
    active = np.ones(b, bool)
    tol = F32(tolerance)
    cur = 0
    for _ in range(limit):
        src, dst = bufs[cur], bufs[1 - cur]
        east, west = src[:, 1:-1, 2:], src[:, 1:-1, :-2]
        north, south = src[:, :-2, 1:-1], src[:, 2:, 1:-1]
        left_nb, right_nb = (east, west) if grid.mirrored else (west, east)
        current = src[:, 1:-1, 1:-1]
        new = dst[:, 1:-1, 1:-1]
        # nt1 = vz * (k_l/u * T_l + k_r/u * T_r + h * T_inf), in sbsim's order of operations
        np.multiply(grid.k_left_u, left_nb, out=acc)
        np.multiply(grid.k_right_u, right_nb, out=tmp)
        acc += tmp
        acc += conv_h
        acc *= grid.vz
        # nt2 = uz * (k_b/v * T_below + k_t/v * T_above + h * T_inf)
        np.multiply(grid.k_bottom_v, south, out=tmp)
        np.multiply(grid.k_top_v, north, out=delta)
        tmp += delta
        tmp += conv_v
        tmp *= grid.uz
        acc += tmp
        acc += stored
        acc += input_q
        np.divide(acc, denom, out=new)
        np.copyto(new, t_col, where=exterior)
        np.subtract(new, current, out=delta)
        np.abs(delta, out=delta)
        step_delta = delta.reshape(b, -1).max(axis=1)
        iterations[active] += 1
        last_delta[active] = step_delta[active]
        done = active & (step_delta <= tol)
        out[done] = new[done]
        active &= ~done
        cur = 1 - cur
        if not active.any():
            return out, iterations, last_delta
    out[active] = bufs[cur][active, 1:-1, 1:-1]
    return out, iterations, last_delta
