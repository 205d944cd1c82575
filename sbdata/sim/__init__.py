"""The SB1 building's physics as pure functions over batched numpy arrays (a leading batch axis B).

The core of the package: it imports nothing from `sbdata` outside `sbdata.sim` except `sbdata.jsonfiles`
(atomic writes of fitted networks). `simulator` is the public entry point (`make_building`, `reset`, `step`)
and assembles the sub-packages; `physics` (the `Physics` switches), `config` (sbsim's constants), `errors` and
`jit` (numba compilation) sit below everything else. The sub-packages, each importing only the core and the
sub-packages named in its own docstring:

- `plan`: floor plans in sbsim's format and the SB1-like plan generator;
- `inputs`: what no action changes: the clock, weather, occupancy, the thermostats' schedule, `exogenous`;
- `thermal`: the two thermal fidelities: the control-volume grid and its Jacobi solve (`grid`,
  `grid_kernels`, `grid_model`, `shuffle`, and the exact direct solve `implicit`), the reduced-order zone
  network (`zone_model`) and the direct solve projected onto its nodes and modes (`projection`);
- `hvac`: the devices (VAVs, AHU, boiler, pumps, fans) and the compiled step loops that run them and account
  their energy;
- `costs`: tariffs, carbon intensities and sbsim's 3C reward.

`spinup` (reset fields from the building's own operation), `zone_fit` (the zone network fitted to recorded
grid trajectories) and `reference` (replaying sbsim's recorded runs) drive the simulator and sit above it.
"""
