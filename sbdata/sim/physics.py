"""`Physics`: every sbsim quirk that changes numbers, and every part of the realistic profile, as a named switch.

`Physics.sbsim()` (the default) keeps each quirk exactly as sbsim's SB1 has it; `Physics.corrected()`
turns on the physically consistent alternative of each; `Physics.realistic()` adds the parts that upstream
sbsim and building simulators now have (the exact implicit step, interior mass, internal gains).
`docs/physics.md` lists every switch with what it does and its measured effect. Fields are plain values so a
`Physics` hashes and serialises.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

SOLVERS = ("jacobi", "direct")
PLANTS = ("sbsim", "sized")
PROFILE_PARTS = (
    "solver",
    "series_faces",
    "interior_mass",
    "internal_gains",
    "solar_gains",
    "plant",
    "interior_radiation",
)
"""The switches of the realistic profile's parts; every other field is an sbsim quirk."""


@dataclass(frozen=True)
class Physics:
    """Switches for sbsim's quirks (spec §13). True / sbsim's value = sbsim's behaviour."""

    # Thermal grid (spec §2)
    cp_squared_capacity: bool = True  # TF solver's rho*c_p*c_p capacity term (False: rho*c_p)
    swapped_interior_wall_properties: bool = True  # gin swaps interior-wall density and c_p
    mirrored_horizontal_neighbours: bool = True  # k_left multiplies the right neighbour (and vice versa)
    convergence_tolerance_k: float = 0.1  # Jacobi stops when max |increment| <= this (K)
    iteration_limit: int = 100  # Jacobi iterations per step
    shuffle_probability: float = 1.0  # within-room convection shuffle probability p (0 = off)
    shuffle_distance: int = 5  # compared with the *squared* offset, so the radius is sqrt(5) CVs
    diffuser_buffer_columns: bool = False  # sbsim applies the 3-CV wall buffer to rows only
    heat_lag_one_step: bool = True  # VAV heat computed in step k enters the solve of step k+1
    # Air side (spec §3.1, §3.2)
    vav_discharge_above_water: bool = True  # T_d may exceed the water temperature (second-law violation)
    recirculation_whole_grid: bool = True  # T_rec is the mean of every CV, walls and outside cells included
    # Boiler (spec §3.3)
    boiler_return_from_discharge_air: bool = True  # return water = mean VAV discharge *air* temperature
    boiler_tank_without_density: bool = True  # tank heating term uses 1.5 "kg" of water for 1.5 m3
    # Accounting (spec §5, §6)
    utc_tariff_clock: bool = True  # tariff hour, work day, carbon hour and gas month read in UTC
    occupancy_double_query: bool = True  # occupancy is stepped twice per env step (obs, then reward)
    # The realistic profile's parts (spec-free: upstream sbsim's newer code and building simulators)
    solver: str = "jacobi"  # "direct": the exact backward-Euler step, factored once (sbdata.sim.thermal.implicit)
    series_faces: bool = False  # direct: half-CV resistances in series, the outside film in series (conserves heat)
    interior_mass: bool = False  # direct: a mass node under every air CV (BuildingConfig.interior_mass)
    internal_gains: bool = False  # occupants, lighting and plug loads heat the zone air (GainsConfig)
    solar_gains: bool = False  # sun through the façades' windows heats the zone air (SolarConfig, pvlib)
    plant: str = "sbsim"  # "sized": VAVs sized per zone, supply-air control, efficiencies (PlantConfig)
    interior_radiation: bool = False  # direct: a room's walls exchange longwave radiation (off in realistic() for now)

    @classmethod
    def sbsim(cls) -> Physics:
        """sbsim's SB1 model, every quirk kept."""
        return cls()

    @classmethod
    def corrected(cls) -> Physics:
        """Every quirk replaced by its physically consistent alternative."""
        return cls(
            cp_squared_capacity=False,
            swapped_interior_wall_properties=False,
            mirrored_horizontal_neighbours=False,
            convergence_tolerance_k=0.01,
            iteration_limit=300,
            diffuser_buffer_columns=True,
            heat_lag_one_step=False,
            vav_discharge_above_water=False,
            recirculation_whole_grid=False,
            boiler_return_from_discharge_air=False,
            boiler_tank_without_density=False,
            utc_tariff_clock=False,
            occupancy_double_query=False,
        )

    @classmethod
    def realistic(cls) -> Physics:
        """The realistic profile: every quirk corrected, the exact implicit step with series faces, interior mass,
        internal and solar gains and the sized plant (its materials and devices: `sbdata.sim.profiles`)."""
        return cls.corrected().replace(
            solver="direct", series_faces=True, interior_mass=True, internal_gains=True, solar_gains=True, plant="sized"
        )

    @classmethod
    def named(cls, name: str | Physics) -> Physics:
        """`"sbsim"`, `"corrected"` or `"realistic"` (or a `Physics`, returned as is); the configurations each
        profile runs with are in `sbdata.sim.profiles`."""
        if isinstance(name, Physics):
            return name
        presets = {"sbsim": cls.sbsim, "corrected": cls.corrected, "realistic": cls.realistic}
        if name not in presets:
            raise ValueError(f"unknown physics {name!r}: allowed are {sorted(presets)} or a Physics instance")
        return presets[name]()

    def replace(self, **changes) -> Physics:
        """A copy with some switches changed; unknown names raise `TypeError` naming them."""
        unknown = set(changes) - {f.name for f in dataclasses.fields(self)}
        if unknown:
            raise TypeError(f"unknown Physics switches {sorted(unknown)}")
        return dataclasses.replace(self, **changes)

    def __post_init__(self) -> None:
        if not self.convergence_tolerance_k > 0:
            raise ValueError(f"convergence_tolerance_k must be > 0 K, got {self.convergence_tolerance_k}")
        if self.iteration_limit < 1:
            raise ValueError(f"iteration_limit must be >= 1, got {self.iteration_limit}")
        if not 0.0 <= self.shuffle_probability <= 1.0:
            raise ValueError(f"shuffle_probability must be in [0, 1], got {self.shuffle_probability}")
        if self.shuffle_distance < 0:
            raise ValueError(f"shuffle_distance must be >= 0, got {self.shuffle_distance}")
        if self.plant not in PLANTS:
            raise ValueError(f"unknown plant {self.plant!r}: allowed are {', '.join(PLANTS)}")
        if self.plant == "sized" and self.solver != "direct":
            raise ValueError("the sized plant is sized on the exact implicit step: it needs solver='direct'")
        if self.solver not in SOLVERS:
            raise ValueError(f"unknown solver {self.solver!r}: allowed are {', '.join(SOLVERS)}")
        if self.solver == "direct" and (self.cp_squared_capacity or self.mirrored_horizontal_neighbours):
            raise ValueError(
                "solver 'direct' solves the exact step, which stores rho*c_p once and couples each face to its own "
                "neighbour: set cp_squared_capacity=False and mirrored_horizontal_neighbours=False"
            )
        for name in ("series_faces", "interior_mass", "interior_radiation"):
            if getattr(self, name) and self.solver != "direct":
                raise ValueError(f"{name} is a part of the exact implicit step: it needs solver='direct'")
