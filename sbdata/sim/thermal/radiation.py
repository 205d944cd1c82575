"""Interior longwave radiation between the walls of each room (`Physics.interior_radiation`), linearised.

Upstream sbsim (google/sbsim `smart_control/simulator/building_radiation_utils.py`) exchanges longwave radiation
between the wall CVs that face a room's air by the net-radiation (radiosity) method: with emissivities eps and
view factors F, A~_ij = (delta_ij - (1 - eps_i) F_ij) / eps_i, and the net flux *leaving* each surface is
q = sigma (I - F) A~^-1 T^4 (`a_tilde_inverse`, `exchange_matrix`, `net_flux_leaving` here, checked against its
tests). It keeps the flux on the right-hand side, a Picard iteration per step.

Here the exchange is part of the exact implicit step's matrix instead (`sbdata.sim.thermal.implicit`), so the
step stays one linear solve and conserves energy:

- each surface is an interior-wall CV (its own temperature standing for its surface's, as upstream's) with the
  faces it turns to one zone's air, of area A = faces x CV size x floor height, at upstream's interior-wall
  emissivity 0.8. As upstream's, the envelope's CVs take no part: their temperature is that of the middle of
  the wall, and exchanging radiation there would bypass half of its insulation (measured: with the envelope's
  CVs in, the realistic building's steady-state UA rose by 44%);
- the view factors are the uniform ones by area, F_ij = A_j / sum(A) over the room's surfaces (every surface sees
  the room's whole wall area, itself included by its own share, where upstream splits 1 / (surfaces in line of
  sight)). With them the radiosity solution is exactly a star: every surface exchanges with one node of the room,
  net flux leaving i = eps_i (E_i - H), H = sum(A_j eps_j E_j) / sum(A_j eps_j) (`star_flux_leaving`; the room's
  irradiation H);
- E = sigma T^4 is linearised about `radiation_mean_k`: each surface couples to its room's node by the conductance
  G_i = 4 sigma T_m^3 eps_i A_i (W/K), and the node, which stores nothing, is one more unknown of the sparse
  system per room (a room with all its surfaces exchanging directly would be a dense block of the factor).

Imports only the simulator core (config) and `plan`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sbdata.sim.config import BuildingConfig
from sbdata.sim.plan.floorplan import FloorPlan

SIGMA = 5.67e-8  # W/m2/K4, upstream's Stefan-Boltzmann constant


def a_tilde_inverse(emissivity: np.ndarray, view_factors: np.ndarray) -> np.ndarray:
    """Upstream's A~^-1: A~_ij = (delta_ij - (1 - eps_i) F_ij) / eps_i maps radiosities to emissive powers."""
    eps = np.asarray(emissivity, np.float64)
    f = np.asarray(view_factors, np.float64)
    return np.linalg.inv((np.eye(len(eps)) - (1.0 - eps)[:, None] * f) / eps[:, None])


def exchange_matrix(emissivity: np.ndarray, view_factors: np.ndarray) -> np.ndarray:
    """Upstream's IFA_inv = (I - F) A~^-1: sigma times it maps T^4 to the net flux leaving each surface."""
    f = np.asarray(view_factors, np.float64)
    return (np.eye(len(f)) - f) @ a_tilde_inverse(emissivity, f)


def net_flux_leaving(temps_k: np.ndarray, ifa_inv: np.ndarray) -> np.ndarray:
    """Net radiative flux leaving each surface (W/m2): sigma IFA_inv T^4 (upstream's sign)."""
    return SIGMA * np.asarray(ifa_inv) @ np.asarray(temps_k, np.float64) ** 4


def star_flux_leaving(temps_k: np.ndarray, emissivity: np.ndarray, area_m2: np.ndarray) -> np.ndarray:
    """The same flux for the uniform view factors by area, F_ij = A_j / sum(A): eps_i (E_i - H), H the room's
    irradiation sum(A eps E) / sum(A eps)."""
    e = SIGMA * np.asarray(temps_k, np.float64) ** 4
    weight = np.asarray(emissivity, np.float64) * np.asarray(area_m2, np.float64)
    return np.asarray(emissivity) * (e - (weight @ e) / weight.sum())


def radiative_coefficient(mean_k: float) -> float:
    """The linearised black-body coefficient 4 sigma T_m^3 (W/m2/K): d(sigma T^4)/dT at `mean_k`."""
    return 4.0 * SIGMA * float(mean_k) ** 3


@dataclass(frozen=True)
class RadiantSurfaces:
    """The wall surfaces of every room, one per (wall CV, zone) it faces: its flat grid index, the room's node,
    area (m2), emissivity and conductance to the node (W/K)."""

    cell: np.ndarray  # (S,) flat (row-major) index of the wall CV
    node: np.ndarray  # (S,) room node, 0..R-1 (the rooms that have a surface, in zone order)
    zone: np.ndarray  # (R,) the zone of each node
    area_m2: np.ndarray
    emissivity: np.ndarray
    conductance: np.ndarray

    @property
    def n_nodes(self) -> int:
        return len(self.zone)


def _check(cfg: BuildingConfig) -> None:
    value = cfg.interior_wall_emissivity
    if not (np.isfinite(value) and 0.0 < value <= 1.0):
        raise ValueError(f"interior_wall_emissivity must be in (0, 1], got {value!r}")
    if not (np.isfinite(cfg.radiation_mean_k) and cfg.radiation_mean_k > 0):
        raise ValueError(f"radiation_mean_k must be a positive temperature (K), got {cfg.radiation_mean_k!r}")


def radiant_surfaces(fp: FloorPlan, cfg: BuildingConfig) -> RadiantSurfaces:
    """Every interior-wall CV with a face to a zone's air, per zone it faces."""
    _check(cfg)
    h, w = fp.shape
    wall = fp.interior_wall & ~fp.exterior
    rows, cols = np.nonzero(wall)
    cells, zones = [], []
    for di, dj in ((0, 1), (0, -1), (1, 0), (-1, 0)):
        i, j = rows + di, cols + dj
        on = (i >= 0) & (i < h) & (j >= 0) & (j < w)
        zone = np.full(len(rows), -1)
        zone[on] = fp.zone_id[i[on], j[on]]
        facing = zone >= 0
        cells.append(rows[facing] * w + cols[facing]), zones.append(zone[facing])
    cell, zone = np.concatenate(cells), np.concatenate(zones)
    pairs, faces = np.unique(np.stack([zone, cell]), axis=1, return_counts=True)  # sorted by zone, then cell
    zone, cell = pairs
    rooms, node = np.unique(zone, return_inverse=True)
    area = faces * cfg.cell_size_m * cfg.floor_height_m
    emissivity = np.full(len(cell), float(cfg.interior_wall_emissivity))
    conductance = radiative_coefficient(cfg.radiation_mean_k) * emissivity * area
    return RadiantSurfaces(cell, node, rooms, area, emissivity, conductance)
