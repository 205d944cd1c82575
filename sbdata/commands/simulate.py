"""`sbdata simulate`: run the SB1 simulator under a setpoint policy and print per-day totals."""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

from sbdata.argtypes import HelpFormatter, non_negative_int, number, positive_int
from sbdata.simulate import (
    POLICIES,
    STEPS_PER_DAY,
    TIME_ZONE,
    SimulationConfig,
    SimulationResult,
    local_iso,
    run_simulation,
)

DEFAULTS = SimulationConfig()

POLICY_HELP = (
    "min-action: 310 K water / 285 K air at all times; "
    "schedule: Mon-Fri 06:00-19:00 US/Pacific 350 K water / 292 K air, else 315 K / 285 K; "
    "constant: --water and --air"
)

# (header, unit, key, format) for the plain-text table.
COLUMNS = [
    ("elec", "USD", "electricity_cost_usd", "{:.2f}"),
    ("elec capped", "USD", "electricity_cost_capped_usd", "{:.2f}"),
    ("gas", "USD", "gas_cost_usd", "{:.2f}"),
    ("total", "USD", "total_cost_usd", "{:.2f}"),
    ("CO2", "kg", "co2_kg", "{:.1f}"),
    ("comfort viol.", "% occ.", "comfort_violation_pct", "{:.1f}"),
    ("fan", "kWh", "fan_kwh", "{:.1f}"),
    ("AHU thermal", "kWh", "ahu_thermal_kwh", "{:.1f}"),
    ("pump", "kWh", "pump_kwh", "{:.2f}"),
    ("boiler gas", "kWh", "boiler_gas_kwh", "{:.1f}"),
    ("zone mean", "°C", "mean_zone_temp_k", "{:.2f}"),
    ("Jacobi", "iter/step", "mean_iterations", "{:.1f}"),
]


def add_parser(commands) -> None:
    """Add `sbdata simulate` to the subcommands `commands` (an argparse subparsers action)."""
    sim = commands.add_parser(
        "simulate",
        help="run the SB1 simulator under a setpoint policy and print per-day totals",
        description=(
            "Simulate the SB1 building in 300 s steps (288 per day) under a native setpoint policy and "
            "print per-day totals: costs (USD), CO2 (kg), energy by device (kWh) and comfort violations "
            "(% of occupied zone-steps). Built-in default: the generated SB1-like plan at full size, a "
            "15-20 °C sinusoid on the local clock, 2023-07-06 00:00 US/Pacific, min-action, 1 day "
            "(about 0.04 s a step at full size, 12 s a day, on an idle core of the project's machine; "
            "docs/validation.md)."
        ),
        formatter_class=HelpFormatter,
    )
    plan = sim.add_argument_group("floor plan (default: the generated SB1-like plan, scale 1.0, seed 0)")
    plan.add_argument("--plan", metavar="PATH.npy", help="sbsim floor plan: 0 air, 1 wall, 2 exterior; 0.1 m cells")
    plan.add_argument(
        "--scale",
        type=number,
        metavar="S",
        help="linear scale of the generated plan (default 1.0 = full size, 126 zones; 0.15 is a quick small one)",
    )
    plan.add_argument("--plan-seed", type=non_negative_int, metavar="N", help="seed of the generated plan (default 0)")

    weather = sim.add_argument_group("weather (default: sinusoid 288.15-293.15 K on the local clock)")
    source = weather.add_mutually_exclusive_group()
    source.add_argument("--weather", metavar="CSV", help="sbsim-format CSV: Time (YYYYMMDD-HHMM, UTC), TempF (°F)")
    source.add_argument(
        "--sinusoid",
        nargs=2,
        type=number,
        metavar=("LOW_K", "HIGH_K"),
        help="outdoor sinusoid in K: LOW_K at midnight, HIGH_K at noon (default 288.15 293.15)",
    )
    weather.add_argument(
        "--sinusoid-clock",
        choices=("local", "utc"),
        default=DEFAULTS.sinusoid_clock,
        help="whose midnight the sinusoid uses: US/Pacific local time or UTC",
    )

    runs = sim.add_argument_group("run")
    runs.add_argument(
        "--start",
        default=DEFAULTS.start,
        metavar="ISO",
        help="start time, ISO 8601; naive times are US/Pacific local time",
    )
    runs.add_argument("--days", type=positive_int, default=DEFAULTS.days, metavar="N", help="days of 288 steps")
    runs.add_argument(
        "--steps",
        type=positive_int,
        metavar="N",
        help=f"run exactly N steps of 300 s instead of days x {STEPS_PER_DAY} (for quick looks)",
    )
    runs.add_argument("--policy", default=DEFAULTS.policy, metavar="{" + ",".join(POLICIES) + "}", help=POLICY_HELP)
    runs.add_argument("--water", type=number, metavar="K", help="'constant' boiler water setpoint, 273.15-373.15 K")
    runs.add_argument("--air", type=number, metavar="K", help="'constant' AHU supply-air setpoint, 273.15-323.15 K")
    runs.add_argument(
        "--initial-temp",
        type=number,
        default=DEFAULTS.initial_temp_k,
        metavar="K",
        help="initial temperature of every cell, K",
    )
    runs.add_argument(
        "--physics",
        choices=("sbsim", "corrected"),
        default=DEFAULTS.physics,
        help="sbsim: every sbsim quirk kept; corrected: physically consistent alternatives",
    )
    runs.add_argument(
        "--shuffle-seed",
        type=non_negative_int,
        default=DEFAULTS.shuffle_seed,
        metavar="N",
        help="seed of the within-room air shuffle",
    )

    output = sim.add_argument_group("output")
    output.add_argument("--json", action="store_true", help="print one JSON object: config, per-day totals, total")
    output.add_argument("--render", metavar="OUT.png", help="save a PNG of the temperature grid (°C)")
    output.add_argument(
        "--render-step",
        type=non_negative_int,
        metavar="K",
        help="grid after K steps to render (0 = initial; default: the last step)",
    )
    output.add_argument("--quiet", action="store_true", help="no progress bar (it is also off when stderr is no TTY)")
    sim.set_defaults(run=run)


def config_from_args(args: argparse.Namespace) -> SimulationConfig:
    """A `SimulationConfig` from parsed `simulate` arguments; `ValueError` for conflicting options."""
    if args.plan is not None and (args.scale is not None or args.plan_seed is not None):
        raise ValueError("--plan reads a plan file; --scale and --plan-seed only apply to the generated plan")
    if args.scale is not None and not (math.isfinite(args.scale) and args.scale > 0):
        raise ValueError(f"--scale must be a positive finite number, got {args.scale!r}")
    if args.weather is not None and args.sinusoid_clock != DEFAULTS.sinusoid_clock:
        raise ValueError("--sinusoid-clock only applies to --sinusoid")
    if args.render_step is not None and args.render is None:
        raise ValueError("--render-step needs --render OUT.png")
    if args.render is not None:
        if Path(args.render).suffix.lower() != ".png":
            raise ValueError(f"--render writes a PNG image: give a file name ending in .png, got {args.render!r}")
        parent = Path(args.render).resolve().parent
        if not parent.is_dir():
            raise ValueError(f"cannot write --render {args.render!r}: directory {str(parent)!r} does not exist")
    if args.policy not in POLICIES:
        raise ValueError(f"unknown policy {args.policy!r}: allowed policies are {', '.join(POLICIES)}")
    return SimulationConfig(
        plan_path=args.plan,
        plan_scale=args.scale if args.scale is not None else DEFAULTS.plan_scale,
        plan_seed=args.plan_seed if args.plan_seed is not None else DEFAULTS.plan_seed,
        weather_csv=args.weather,
        sinusoid_k=tuple(args.sinusoid) if args.sinusoid is not None else DEFAULTS.sinusoid_k,
        sinusoid_clock=args.sinusoid_clock,
        start=args.start,
        days=args.days,
        steps=args.steps,
        policy=args.policy,
        water_k=args.water,
        air_k=args.air,
        initial_temp_k=args.initial_temp,
        physics=args.physics,
        shuffle_seed=args.shuffle_seed,
    )


def describe(config: SimulationConfig) -> list[str]:
    """Plain-text lines naming the scenario."""
    if config.plan_path is not None:
        plan = f"plan file {config.plan_path}"
    else:
        plan = f"generated SB1-like plan (scale {config.plan_scale:g}, seed {config.plan_seed})"
    if config.weather_csv is not None:
        weather = f"weather file {config.weather_csv}"
    else:
        low, high = config.sinusoid_k
        weather = f"sinusoid {low:g}-{high:g} K ({config.sinusoid_clock} clock)"
    policy = config.policy
    if policy == "constant":
        policy += f" (water {config.water_k:g} K, air {config.air_k:g} K)"
    return [
        f"plan:    {plan}",
        "         uncalibrated: the generator's plan and a uniform initial temperature, not the calibrated "
        "scenarios (`sbdata floor --help` lists them) that `sbdata floor`, the datasets and the trainers run",
        f"weather: {weather}",
        f"policy:  {policy}; physics {config.physics}; initial {config.initial_temp_k:g} K; "
        f"shuffle seed {config.shuffle_seed}",
    ]


def format_table(result: SimulationResult) -> str:
    """A plain-text table: one row per day (and a total row for several days), units under the headers."""
    rows = [(str(d["day"]), d["start_local"], str(d["steps"]), d) for d in result.days]
    if len(result.days) > 1:
        rows.append(("all", result.total["start_local"], str(result.total["steps"]), result.total))
    cells = []
    for day, start, steps, values in rows:
        line = [day, start, steps]
        for _, _, key, fmt in COLUMNS:
            value = values[key]
            line.append(fmt.format(value - 273.15 if key == "mean_zone_temp_k" else value))
        cells.append(line)
    headers = [("day", ""), ("start", TIME_ZONE), ("steps", "300 s")] + [(h, u) for h, u, _, _ in COLUMNS]
    widths = [max(len(h), len(u), *(len(c[i]) for c in cells)) for i, (h, u) in enumerate(headers)]
    left = {0, 1}

    def fmt_line(values: list[str]) -> str:
        padded = [v.ljust(w) if i in left else v.rjust(w) for i, (v, w) in enumerate(zip(values, widths, strict=True))]
        return "  ".join(padded).rstrip()

    out = [fmt_line([h for h, _ in headers]), fmt_line([u for _, u in headers])]
    out.append("  ".join("-" * w for w in widths))
    out.extend(fmt_line(c) for c in cells)
    return "\n".join(out)


def run(args: argparse.Namespace) -> int:
    """Run `sbdata simulate`; returns the exit status."""
    config = config_from_args(args)
    render_step = None
    if args.render is not None:
        render_step = args.render_step if args.render_step is not None else config.n_steps
    progress = not args.quiet and sys.stderr.isatty()
    result = run_simulation(config, render_step=render_step, progress=progress)
    if args.render is not None:
        from sbdata.render import render_grid  # matplotlib only when asked for

        title = (
            f"SB1 grid after {result.render_step} of {result.n_steps} steps, "
            f"{local_iso(result.render_time_utc)} ({config.policy}, {config.physics} physics)"
        )
        render_grid(result.floorplan, result.render_grid_k, args.render, title)
    if args.json:
        print(json.dumps(result.to_json_dict(), indent=2, allow_nan=False))
        return 0
    fp = result.floorplan
    print("\n".join(describe(config)))
    print(
        f"building: {fp.shape[0]} x {fp.shape[1]} cells of {fp.cell_size_m:g} m, {fp.n_zones} zones, "
        f"{fp.floor_area_m2:,.0f} m² of zone air"
    )
    print()
    print(format_table(result))
    print()
    extra = f"; grid rendered to {args.render}" if args.render is not None else ""
    print(f"{result.n_steps} steps in {result.wall_time_s:.1f} s{extra}")
    return 0
