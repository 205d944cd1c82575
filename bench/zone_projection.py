"""The grid's own system projected onto the zone network's nodes and modes (no fit), against the grid.

    python bench/zone_projection.py --scenario sb1-realistic-winter-days --work DIR --modes 2
    python bench/zone_projection.py --scenario sb1-realistic-winter-days --work DIR --whole --dates 2023-01-29

On every held-out date of a day-sampling scenario on the direct solve (the realistic profile), each reduced
model of `sbdata.sim.thermal.projection` (nodes only, then nodes and 1..`--modes` modes a zone, the modes of
`sbdata.fit_zone.fitted_modes`) is run against the grid's recorded day under the four fitting policies
(`bench/zone_limits.py`'s recordings, reused from `--work`):

- open loop, the grid's recorded heat and weather replayed into it (its physics without the thermostats);
- closed loop, as the zone fidelity: its own thermostats, VAVs and plant (`zone_limits` part 4's check), zone
  temperatures and the day's cost against the grid's, and the count of day-policies within 0.05 K and 1%.

`--whole`: also the grid's own system without its within-room shuffle (basis: every unknown), open loop only:
how far the shuffle alone moves the zone means.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time
from pathlib import Path

import numpy as np
import scipy.sparse as sp

from sbdata.fit_zone import POLICY_NAMES, STEPS_PER_DAY, _check_day, fitted_modes, recorded_date
from sbdata.machine import cpu_model
from sbdata.scenarios import build as build_building
from sbdata.scenarios import get_scenario, grid_run_fields
from sbdata.sim.thermal.projection import WALLS, ProjectedModel, coupled_system, project
from sbdata.sim.zone_fit import Trajectory


def replayed(model: ProjectedModel, traj: Trajectory, field: np.ndarray) -> np.ndarray:
    """(B,) zone-temperature RMSE (K) of `model` open loop on the grid's recorded heat and weather."""
    x = model.initial(field, traj.heat_w.shape[1])
    sq = np.zeros(traj.heat_w.shape[1])
    for k in range(len(traj.heat_w)):
        x, _, _ = model.advance(x, traj.heat_w[k], traj.outside_k[k])
        sq += ((model.zone_means(x) - traj.zone_post[k]) ** 2).mean(axis=1)
    return np.sqrt(sq / len(traj.heat_w))


def step_seconds(advance, x, heat: np.ndarray, outside: np.ndarray, repeats: int = 50) -> float:
    """Median wall time (s) of one `advance(x, heat, outside)` step of one building."""
    times = []
    for _ in range(repeats):
        clock = time.perf_counter()
        advance(x, heat, outside)
        times.append(time.perf_counter() - clock)
    return float(np.median(times))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--scenario", default="sb1-realistic-winter-days")
    ap.add_argument("--work", type=Path, help="folder of recorded grid days (bench/zone_limits.py's), reused")
    ap.add_argument("--modes", type=int, default=0, help="also nodes with 1..N modes a zone (fit_zone.fitted_modes)")
    ap.add_argument("--whole", action="store_true", help="also the grid's own system without the shuffle")
    ap.add_argument("--walls", default="cvs", choices=WALLS, help="interior walls: each CV, or a node per zone")
    ap.add_argument("--dates", help="held-out dates, comma-separated (default: all of them)")
    args = ap.parse_args()
    sc = get_scenario(args.scenario)
    grid = build_building(sc, fidelity="grid")
    try:
        _, _, with_mass = coupled_system(grid.thermal)
    except ValueError as error:
        raise SystemExit(f"{sc.name}: {error}") from None
    fields = grid_run_fields(sc, progress=True)
    dates, held = sc.run_dates(), sc.held_out_dates()
    if args.dates:
        if unknown := [d for d in args.dates.split(",") if d not in held]:
            raise SystemExit(f"--dates: {', '.join(unknown)} not held-out dates of {sc.name}: {', '.join(held)}")
        held = args.dates.split(",")
    zone = build_building(sc, fidelity="zone")
    print(f"{sc.name}, full size, on {cpu_model()}; {grid.thermal.implicit.n} CVs", flush=True)
    modes = fitted_modes(grid, sc, fields, args.modes, args.work, progress=True) if args.modes else None
    z = grid.n_zones
    variants: dict[str, dict] = {}
    if args.whole:
        variants["the grid's system, no shuffle"] = {"basis": sp.identity(grid.thermal.implicit.n + len(with_mass)),
                                                     "closed_loop": False}  # fmt: skip
    variants["the nodes"] = {"modes": None, "closed_loop": True}
    for k in range(1, args.modes + 1):
        keep = (np.arange(z)[:, None] * args.modes + np.arange(k)[None, :]).ravel()
        variants[f"the nodes and {k} mode{'s' * (k > 1)} a zone"] = {"modes": modes[keep], "closed_loop": True}
    result: dict = {"scenario": sc.name, "dates": held, "walls": args.walls, "cpu": cpu_model(), "variants": {}}
    # One building's thermal step, for scale: the grid's direct solve and the shipped zone network.
    field = fields[dates.index(held[0])][None]
    heat, outside = np.full((1, z), 2000.0), np.full(1, 278.0)
    mass = grid.thermal.initial_mass(field)
    grid_step = step_seconds(lambda x, q, t: grid.thermal.advance_with_mass(x, mass, q, t, [np.random.default_rng(0)]),
                             field, heat, outside, repeats=10)  # fmt: skip
    network = zone.thermal
    network_step = step_seconds(network.advance, network.initial(field, 1), heat, outside)
    result["step_s"] = {"grid": grid_step, "shipped network": network_step}
    print(f"  one building's thermal step: the grid {1e3 * grid_step:.1f} ms, the shipped network "
          f"{1e3 * network_step:.3f} ms", flush=True)  # fmt: skip
    for label, v in variants.items():
        clock = time.perf_counter()
        model = project(grid.thermal, basis=v.get("basis"), modes=v.get("modes"), walls=args.walls)
        built = time.perf_counter() - clock
        seconds = step_seconds(model.advance, model.initial(field, 1), heat, outside)
        rows = []
        for d in held:
            traj = recorded_date(grid, sc, d, fields[dates.index(d)], args.work, progress=True)
            open_loop = replayed(model, traj, fields[dates.index(d)])
            closed = [{}] * len(POLICY_NAMES)
            if v["closed_loop"]:
                building = dataclasses.replace(zone, thermal=model)
                closed = _check_day(building, traj, sc.date_start_utc(d), fields[dates.index(d)], model, STEPS_PER_DAY)
            rows += [{"date": d, "policy": p, "replayed_rmse_k": float(e), **c}
                     for p, e, c in zip(POLICY_NAMES, open_loop, closed, strict=True)]  # fmt: skip
        e = np.array([r["replayed_rmse_k"] for r in rows])
        entry = {"unknowns": model.n, "build_s": built, "step_s": seconds, "wall_s": time.perf_counter() - clock,
                 "replayed_rmse_mean_k": float(e.mean()), "replayed_rmse_max_k": float(e.max()),
                 "replayed_within_0.05_k": int((e <= 0.05).sum()), "rows": rows}  # fmt: skip
        line = f"  {label} ({model.n} unknowns): replayed RMSE mean {e.mean():.3f} K, worst {e.max():.3f} K, " + (
            f"{(e <= 0.05).sum()} of {len(e)} within 0.05 K"
        )
        if v["closed_loop"]:
            rmse = np.array([r["zone_temp_rmse_k"] for r in rows])
            cost = np.array([abs(r["cost_rel_err"]) for r in rows])
            both = int(((rmse <= 0.05) & (cost <= 0.01)).sum())
            within = [int((rmse <= 0.05).sum()), int((cost <= 0.01).sum()), both, len(rows)]
            entry |= {"rmse_mean_k": float(rmse.mean()), "rmse_max_k": float(rmse.max()),
                      "cost_abs_err_mean": float(cost.mean()), "cost_abs_err_max": float(cost.max()),
                      "within_goal": within}  # fmt: skip
            line += (
                f"; closed loop RMSE mean {rmse.mean():.3f} K, worst {rmse.max():.3f} K, |cost error| mean "
                f"{100 * cost.mean():.2f}%, worst {100 * cost.max():.2f}%; {(rmse <= 0.05).sum()} within 0.05 K, "
                f"{(cost <= 0.01).sum()} within 1%, {both} both, of {len(rows)}"
            )
        print(line + f"; {1e3 * seconds:.2f} ms a step ({entry['wall_s']:.0f} s)", flush=True)
        result["variants"][label] = entry
    print(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
