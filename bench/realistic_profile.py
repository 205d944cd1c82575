"""The realistic physics profile on design days: comfort and the bill under constant setpoints, and each part's effect.

    python bench/realistic_profile.py [--scale 1.0] [--policies 350/291 340/288 ...] [--parts]
    python bench/realistic_profile.py --sky WEATHER.csv [--start 2023-07-10] [--days 7] [--scale 0.5]

A design winter day holds the outdoor air at 0 C (the sized plant's heating design), a design summer day swings
23-35 C (low at midnight, high at noon; its cooling design is 35 C), on a Wednesday (2023-01-11, 2023-07-12).
Each run starts from a uniform 293 K, steps one day to warm the building's mass up and reports the second:
the share of occupied zone-steps inside the comfort window, the day's cost (USD: electricity and gas), the
electricity of the fans, pumps and cooling coil (kWh), the boiler's gas (kWh) and the zones' range (K).

`--parts` reruns one policy with each part of the profile switched off in turn (`Physics.PROFILE_PARTS`;
without the direct solve: sbsim's Jacobi at the corrected profile's 0.01 K and 300 iterations), at `--scale`.
`--parts` also runs the options the profile leaves off (the heat pump for the boiler, interior radiation).
A run whose zones pass 400 K (or overflow) is reported as diverging, at the step it does. The heat pump's
electricity is its own column (0 for the boiler).

`--sky` replays an sbsim-format weather file with a SkyCoverage column (the public Moffett Field file) for
`--days` days from `--start` (local midnight, after one day of warm-up) under the first policy, with the file's
sky cover in the solar gains and without it (pvlib's clear sky), and reports the sun's heat through the windows.
"""

from __future__ import annotations

import argparse
import dataclasses
import time

import numpy as np

from sbdata.sim.inputs.clock import parse_time
from sbdata.sim.inputs.exogenous import sky_cover_pct
from sbdata.sim.inputs.solar import solar_gains_w
from sbdata.sim.inputs.weather import ReplayWeather, SinusoidWeather
from sbdata.sim.physics import Physics
from sbdata.sim.plan.plan_generator import generate_sb1_plan
from sbdata.sim.profiles import REALISTIC_BUILDING, get_profile
from sbdata.sim.simulator import make_building, reset, step

DAYS = {
    "winter": ("2023-01-11T00:00", SinusoidWeather(273.15, 273.15 + 1e-9)),
    "summer": ("2023-07-12T00:00", SinusoidWeather(296.15, 308.15)),
}
PARTS = {
    "all parts": {},
    "no solar gains": {"solar_gains": False},
    "no internal gains": {"internal_gains": False},
    "no interior mass": {"interior_mass": False},
    "sbsim's faces": {"series_faces": False},
    "sbsim's plant": {"plant": "sbsim"},
    "Jacobi, not direct": {"solver": "jacobi", "series_faces": False, "interior_mass": False, "plant": "sbsim"},
    "heat pump, not boiler": {"@plant": {"heat_source": "heat_pump"}},
    "with interior radiation": {"interior_radiation": True},
}


def part_building(plan, weather, change: dict):
    """The realistic building with one part changed (`PARTS`; "@plant" changes the `PlantConfig`)."""
    change = dict(change)
    plant = dataclasses.replace(get_profile("realistic").plant, **change.pop("@plant", {}))
    physics = Physics.realistic().replace(**change)
    return make_building(plan, weather, physics=physics, config=REALISTIC_BUILDING, plant=plant)


def design_day(building, season: str, water_k: float, air_k: float) -> dict:
    """The second day of two under constant setpoints (the first warms the mass up)."""
    return run_days(building, parse_time(DAYS[season][0], "US/Pacific"), 1, water_k, air_k)


def run_days(building, start_utc: float, days: int, water_k: float, air_k: float) -> dict:
    """`days` days under constant setpoints after one day that warms the mass up."""
    n = 288 * (days + 1)
    state = reset(building, start_utc, batch=1, initial_temp=293.0, n_steps=n)
    occupied = outside = 0
    totals = dict.fromkeys(("cost", "fans", "pumps", "cooling", "gas", "heat_pump"), 0.0)
    cop = building.plant.cooling_cop if building.terminals is not None else 1.0
    for k in range(n):
        out = step(building, state, water_k=water_k, air_k=air_k)
        hottest = float(np.max(out["zone_temp_post"]))
        if not np.isfinite(hottest) or hottest > 400.0:
            return {"diverged_at": k, "zone_k": hottest}
        if k < 288:
            continue
        occupied += int(out["occupied_zones"][0])
        outside += int(out["comfort_violations"][0])
        kwh = 300.0 / 3.6e6
        totals["cost"] += float(out["electricity_cost_usd"][0] + out["gas_cost_usd"][0])
        totals["fans"] += float(out["blower_power_w"][0]) * kwh
        totals["pumps"] += float(out["pump_power_w"][0]) * kwh
        totals["cooling"] += max(-float(out["q_ahu_w"][0]), 0.0) / cop * kwh
        totals["gas"] += float(out["boiler_gas_w"][0]) * kwh
        if building.terminals is not None and building.plant.heat_source == "heat_pump":
            others = out["blower_power_w"][0] + out["pump_power_w"][0] + max(-float(out["q_ahu_w"][0]), 0.0) / cop
            totals["heat_pump"] += float(out["electricity_rate_w"][0] - others) * kwh
    zones = out["zone_temp_post"][0]
    comfort = 100.0 * (1 - outside / max(occupied, 1))
    return {"comfort_pct": comfort, **totals, "low_k": zones.min(), "high_k": zones.max()}


HEAD = "| {} | comfort % | cost $ | fans kWh | pumps kWh | cooling kWh | gas kWh | heat pump kWh | zones K | s |"


def row(label: str, r: dict, seconds: float) -> str:
    if "diverged_at" in r:
        where = f"diverges: a zone at {r['zone_k']:.3g} K after step {r['diverged_at']}"
        return f"| {label} | {where} |" + " |" * 7 + f" {seconds:.0f} |"
    return (
        f"| {label} | {r['comfort_pct']:.1f} | {r['cost']:.2f} | {r['fans']:.0f} | {r['pumps']:.1f} | "
        f"{r['cooling']:.0f} | {r['gas']:.0f} | {r['heat_pump']:.0f} | {r['low_k']:.1f}-{r['high_k']:.1f} | "
        f"{seconds:.0f} |"
    )


def sky(args) -> None:
    """The replayed days with the weather file's sky cover in the solar gains, and under pvlib's clear sky."""
    weather = ReplayWeather.from_csv(args.sky)
    plan = generate_sb1_plan(scale=args.scale, cell_size_m=REALISTIC_BUILDING.cell_size_m)
    building = make_building(plan, weather, physics="realistic")
    start = parse_time(f"{args.start}T00:00", "US/Pacific") - 86400.0  # one day of warm-up before it
    water, air = (float(v) for v in args.policies[0].split("/"))
    mid = start + 86400.0 + 300.0 * np.arange(288 * args.days) + 150.0
    print(f"\n{args.days} days from {args.start}, {args.sky}, plan scale {args.scale:g}, {water:g}/{air:g} K")
    print(HEAD.format("sky") + " sun kWh |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for label, use in (("the file's sky cover", True), ("clear sky", False)):
        solar = dataclasses.replace(building.solar, weather_sky_cover=use)
        cover = sky_cover_pct(weather, mid, solar)
        cfg = solar if cover is None else dataclasses.replace(solar, cloud_model="linear")
        sun = float(solar_gains_w(mid, building.windows, cfg, cover).sum()) * 300.0 / 3.6e6
        t = time.perf_counter()
        r = run_days(dataclasses.replace(building, solar=solar), start, args.days, water, air)
        print(row(label, r, time.perf_counter() - t) + f" {sun:.0f} |", flush=True)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--scale", type=float, default=1.0, help="plan scale (1.0: the full SB1, 126 zones)")
    parser.add_argument(
        "--policies", nargs="*", default=["355/295", "350/291", "340/288", "330/286", "310/285", "310/290"],
        help="constant WATER/AIR setpoints (K)",
    )  # fmt: skip
    parser.add_argument("--parts", action="store_true", help="each part's effect under the first policy instead")
    parser.add_argument("--only", nargs="*", help="--parts: only these rows (their labels)")
    parser.add_argument("--sky", help="replay this weather file with and without its sky cover instead")
    parser.add_argument("--start", default="2023-07-10", help="--sky: the first reported local day")
    parser.add_argument("--days", type=int, default=7, help="--sky: days reported")
    args = parser.parse_args()
    if args.sky:
        return sky(args)
    plan = generate_sb1_plan(scale=args.scale, cell_size_m=REALISTIC_BUILDING.cell_size_m)
    head = HEAD
    for season, (_, weather) in DAYS.items():
        print(f"\n{season} design day, plan scale {args.scale:g}")
        print(head.format("part" if args.parts else "water/air K"))
        print("|---|---|---|---|---|---|---|---|---|---|")
        if args.parts:
            water, air = (float(v) for v in args.policies[0].split("/"))
            for label, change in PARTS.items():
                if args.only and label not in args.only:
                    continue
                building = part_building(plan, weather, change)
                t = time.perf_counter()
                print(row(label, design_day(building, season, water, air), time.perf_counter() - t), flush=True)
            continue
        building = make_building(plan, weather, physics="realistic")
        for policy in args.policies:
            water, air = (float(v) for v in policy.split("/"))
            t = time.perf_counter()
            print(row(policy, design_day(building, season, water, air), time.perf_counter() - t), flush=True)
    if not args.parts:
        t = building.terminals
        print(
            f"\nsized plant: {t.air_flow.sum():.2f} kg/s of supply air, design heating "
            f"{t.heating_load_w.sum() / 1e3:.1f} kW, cooling {t.cooling_load_w.sum() / 1e3:.1f} kW over "
            f"{building.floorplan.floor_area_m2:,.0f} m2"
        )


if __name__ == "__main__":
    main()
