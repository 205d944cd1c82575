"""The environment options shared by the commands that run episodes, and the `EnvConfig` they name."""

from __future__ import annotations

import argparse

from sbdata.argtypes import non_negative_int, number


def add_env_arguments(parser: argparse.ArgumentParser) -> None:
    """The environment options shared by commands that run episodes."""
    from sbdata.scenarios import SCENARIOS

    parser.add_argument("--scenario", default="sb1-summer", help=f"scenario name: {', '.join(SCENARIOS)}")
    parser.add_argument("--fidelity", choices=("zone", "grid"), default="zone", help="thermal model")
    parser.add_argument("--physics", choices=("sbsim", "corrected"), help="physics preset (default: the scenario's)")
    parser.add_argument(
        "--uncalibrated",
        action="store_true",
        help="the generator's default plan and a uniform 294 K start instead of the calibrated reset field",
    )
    parser.add_argument(
        "--plan-scale",
        type=number,
        metavar="S",
        help="linear scale of the generated plan (default 1.0); other scales need --uncalibrated and a fit-zone",
    )
    parser.add_argument(
        "--weather",
        metavar="CSV",
        help="an sbsim-format replay file (Time YYYYMMDD-HHMM UTC, TempF) in place of the scenario's weather; a "
        "calibrated scenario spins up its reset field under it on the grid first (minutes, then cached)",
    )
    parser.add_argument(
        "--reset",
        choices=("operational", "conditioned"),
        help="the calibrated reset field: two weeks of the building's own operation (default), or sbdata 0.1's "
        "conditioned spin-up (which matches the paper's floor but stores implausible heat)",
    )
    parser.add_argument(
        "--zone-modes",
        type=non_negative_int,
        metavar="N",
        help="zone fidelity: the network whose state carries N modes a zone (default: the scenario's, 2 for "
        "sb1-*-days and sb1-*-week, else 0; 0 runs the days scenarios' node-mean networks: docs/validation.md)",
    )
    parser.add_argument(
        "--zone-model",
        choices=("network", "projected"),
        help="zone fidelity: the fitted network (default), or the grid's own system projected onto nodes and "
        "modes (realistic day-sampling scenarios and their weeks; `sbdata fit-zone SCENARIO --projected`)",
    )
    for name, what in (("water", "supply water"), ("air", "supply air")):
        parser.add_argument(
            f"--{name}-bounds",
            type=number,
            nargs=2,
            metavar=("LOW", "HIGH"),
            help=f"the {what} setpoints (K) that actions -1 and +1 map onto (default: the scenario's); a floor is "
            "searched and stored for its own box",
        )


def env_flags(args: argparse.Namespace, fidelity: bool = True) -> str:
    """The `add_env_arguments` options of `args` as a command line, for hints that name the same building
    (without --fidelity when `fidelity` is False: floor-search searches at zone fidelity, whatever the floor's)."""
    import shlex

    flags = ["--scenario", args.scenario]
    for flag, value in (("--fidelity", None if args.fidelity == "zone" or not fidelity else args.fidelity),
                        ("--physics", args.physics), ("--plan-scale", args.plan_scale), ("--weather", args.weather),
                        ("--reset", args.reset), ("--zone-modes", args.zone_modes),
                        ("--zone-model", args.zone_model)):  # fmt: skip
        if value is not None:
            flags += [flag, repr(value) if isinstance(value, float) else str(value)]
    for flag, bounds in (("--water-bounds", args.water_bounds), ("--air-bounds", args.air_bounds)):
        if bounds is not None:
            flags += [flag, *(f"{v:g}" for v in bounds)]
    if args.uncalibrated:
        flags.append("--uncalibrated")
    return shlex.join(flags)


def env_config(args: argparse.Namespace):
    from sbdata.env import make_config

    return make_config(
        scenario=args.scenario,
        fidelity=args.fidelity,
        physics=args.physics,
        calibrated=False if args.uncalibrated else None,
        reset=args.reset,
        plan_scale=args.plan_scale,
        weather_csv=args.weather,
        zone_modes=args.zone_modes,
        zone_model=args.zone_model,
        water_bounds_k=None if args.water_bounds is None else tuple(args.water_bounds),
        air_bounds_k=None if args.air_bounds is None else tuple(args.air_bounds),
    )
