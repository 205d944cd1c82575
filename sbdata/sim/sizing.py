"""Sizing the sized plant's VAV boxes (`Physics.plant == "sized"`) for a design winter and a design summer day.

Each zone's design loads come from the building itself: the steady state of its exact heat balance
(`sbdata.sim.thermal.implicit`, no storage) with every zone's air held at the comfort window's heating (or cooling)
setpoint and the outdoor air at the design temperature. The heating load is the heat the zone's air needs then,
times `heating_sizing_factor`; the cooling load is the heat that enters it through the envelope plus its internal
gains at their peak (lighting and plug loads at their schedules' highest hour, every person in) and the sun through
its windows at its peak over the 21st of each month under a clear sky, times `cooling_sizing_factor`. A box's
design air flow is the larger of
what carries the cooling load at the design supply air and what carries the heating load at the design discharge
air, and at least what brings the zone its outdoor air; its coil's water flow carries the heating design at the
design water drop.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from scipy.sparse.linalg import spsolve

from sbdata.sim.config import AIR_HEAT_CAPACITY, WATER_HEAT_CAPACITY, GainsConfig, PlantConfig
from sbdata.sim.plan.floorplan import FloorPlan
from sbdata.sim.thermal.implicit import ImplicitGrid

OUTDOOR_AIR_KG_S_PER_M2 = 0.43e-3 * 1.2  # 0.43 L/s per m2 of floor (the DOE medium office's), as kg/s


@dataclass(frozen=True)
class Terminals:
    """Each zone's VAV box (Z,): design air flow (kg/s), reheat-coil water flow (kg/s), the design loads (W) and
    the heat capacity of the zone's air its controller acts on (J/K)."""

    air_flow: np.ndarray
    water_flow: np.ndarray
    heating_load_w: np.ndarray
    cooling_load_w: np.ndarray
    air_capacity_j_k: np.ndarray


def steady_zone_heat(grid: ImplicitGrid, fp: FloorPlan, inside_k: float, outside_k: float) -> np.ndarray:
    """Heat (W, (Z,)) each zone's air takes in the steady state with every air CV at `inside_k` and the outdoor
    air at `outside_k`: > 0 where the zone loses heat (it must be heated), < 0 where heat enters it."""
    zone = np.concatenate([fp.zone_id.ravel()[grid.unknowns], np.full(grid.n_radiant, -1)])  # radiant nodes: -1
    air = zone >= 0
    stored = grid.padded((grid.storage + grid.mass_weight())[None])[0]
    steady = (grid.matrix - sp.diags(stored)).tocsr()  # no storage: steady state
    rhs = grid.padded((grid.ambient * outside_k)[None])[0]
    walls = np.flatnonzero(~air)
    fixed = np.flatnonzero(air)
    x = np.full(len(zone), float(inside_k))
    x[walls] = spsolve(steady[walls][:, walls].tocsc(), rhs[walls] - steady[walls][:, fixed] @ x[fixed])
    need = steady[fixed] @ x - rhs[fixed]  # heat each air CV needs for its balance
    return np.bincount(zone[fixed], weights=need, minlength=fp.n_zones)


def size_terminals(
    grid: ImplicitGrid,
    fp: FloorPlan,
    plant: PlantConfig,
    comfort_window_k: tuple[float, float],
    gains: GainsConfig | None,
    solar_peak_w: np.ndarray | None = None,
) -> Terminals:
    """The VAV boxes of `fp` for `plant`'s design days, with `gains` at their peak in the cooling design and the
    sun's peak through each zone's windows (`solar_peak_w`, (Z,) W)."""
    heating_sp, cooling_sp = comfort_window_k
    area = fp.zone_cell_counts * fp.cell_size_m**2
    heating = np.maximum(steady_zone_heat(grid, fp, heating_sp, plant.design_heating_outside_k), 0.0)
    heating *= plant.heating_sizing_factor
    envelope = -steady_zone_heat(grid, fp, cooling_sp, plant.design_cooling_outside_k)
    peak = 0.0
    if gains is not None:
        peak = area * (
            gains.lighting_w_per_m2 * max(gains.lighting_work_day)
            + gains.plug_w_per_m2 * max(gains.plug_work_day)
            + gains.sensible_w_per_person / gains.m2_per_person
        )
    if solar_peak_w is not None:
        peak = peak + solar_peak_w
    cooling = np.maximum(envelope + peak, 0.0) * plant.cooling_sizing_factor
    air = np.maximum.reduce(
        [
            cooling / (AIR_HEAT_CAPACITY * (cooling_sp - plant.design_supply_air_k)),
            heating / (AIR_HEAT_CAPACITY * (plant.design_discharge_k - heating_sp)),
            area * OUTDOOR_AIR_KG_S_PER_M2 / max(1.0 - plant.recirculation, 1e-9),
        ]
    )
    coil = air * AIR_HEAT_CAPACITY * (plant.design_discharge_k - plant.design_supply_air_k)
    water = coil / (WATER_HEAT_CAPACITY * plant.design_water_drop_k)
    zone = fp.zone_id.ravel()[grid.unknowns]
    capacity = np.bincount(zone[zone >= 0], weights=grid.storage[zone >= 0] * grid.time_step, minlength=fp.n_zones)
    return Terminals(air, water, heating, cooling, capacity)
