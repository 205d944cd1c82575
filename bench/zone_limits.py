"""What limits the zone fidelity across days: measurements behind docs/validation.md's days tables.

    python bench/zone_limits.py --scenario sb1-winter-days --work /tmp/fitwork17
    python bench/zone_limits.py --scenario sb1-winter-days --date 2023-01-29 --work DIR
    python bench/zone_limits.py --scenario sb1-summer-days --work DIR --variants shipped,modes
    python bench/zone_limits.py --scenario sb1-summer-days --work DIR --grid-only --shift=-0.03,-0.01,0.01 \
        --shift-dates 2023-07-03

For one day-sampling scenario, at full size:

1. the grid's own spread: a held-out date recorded again with other shuffle seeds (the floor any
   deterministic network is measured against);
2. the state a node network leaves out: the grid run again from the date's start field with every node's
   cells set to the node's mean, against the grid from the field itself;
3. the grid's sensitivity to its start: every held-out date (or the `--shift-dates`) run again from its start
   field warmed by `--shift` K (0.02; a comma list, e.g. `--shift=-0.01,0.01`) everywhere, same shuffle seeds
   (how far a model that starts 0.02 K off must end up, once the thermostats near their switching points
   decide differently);
4. networks fitted to the scenario's fitting dates (`sbdata.fit_zone.FIT_DAYS` of them) in variants of
   the structure and the fit: the shipped node-mean one (`shipped`: `zone_modes=0`; the days scenarios' default
   since 2026-12-24 is `modes-excitation`), 3-hour fit windows, a centre node in every large core
   (`centre_cells`), and a state with 2 or 4 modes per zone (`zone_fit.residual_modes`, from snapshots
   every hour of the fitting dates' grid runs), the shipped structure fitted on about twice the
   dates (`dates`: the fitting dates and every other training date; is the fit short of data?), and
   fitted with the identification days of `fit_zone.excitation_policies` as well (`excitation`:
   zones heat independently), and both together (`modes-excitation`: 2 modes a zone, fitted on the
   fitting and the identification days), each checked in closed loop on every held-out date and on the held-out
   week (`sb1-<climate>-week`), with its spectral radius, and on the held-out dates once more with the
   grid's own recorded heat replayed into it (open loop: the network's physics without the thermostats).

`--work` holds recorded grid days and reuses them (the same files `sbdata fit-zone --work` writes for the
shipped layout), the modes and the fitting dates recorded with them; without it every grid day is
recorded again (about a minute and a half each: 15 per layout, 16 more for the modes, 8 for the
excitation, 8 more for both, 7 for part 3).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from sbdata.fit_zone import (
    POLICY_NAMES,
    _check_day,
    fit_policies,
    fitted_modes,
    fitting_dates,
    recorded_date,
)
from sbdata.machine import cpu_model
from sbdata.scenarios import STEPS_PER_DAY, get_scenario, grid_run_fields
from sbdata.scenarios import build as build_building
from sbdata.sim.thermal.zone_model import AIR_LAYERS, ZoneModel, cell_nodes, node_means
from sbdata.sim.zone_fit import Trajectory, fit, record

CENTRE_CELLS = 10
VARIANTS = ("shipped", "windows", "centre", "modes", "dates", "excitation", "modes-excitation")
SHIFT_K = 0.02  # part 3: the start fields warmed by this much (default)
MODES = (2, 4)  # modes per zone; recorded once with the most, the fewer are the leading ones of those


def floats(text: str) -> list[float]:
    """A comma-separated list of numbers (K), for `--shift`."""
    return [float(v) for v in text.split(",")]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--scenario", default="sb1-winter-days")
    ap.add_argument("--date", help="held-out date for parts 1 and 2 (default: the last)")
    ap.add_argument("--work", type=Path, help="folder of recorded grid days, reused")
    ap.add_argument(
        "--variants",
        default=",".join(VARIANTS),
        help=f"networks of part 4, comma-separated among {', '.join(VARIANTS)} (default: all)",
    )
    ap.add_argument(
        "--shift",
        type=floats,
        default=[SHIFT_K],
        help="part 3: K added to every start field, comma-separated for several (a negative first: --shift=-0.01)",
    )
    ap.add_argument("--shift-dates", help="part 3: run dates, comma-separated (default: the held-out dates)")
    ap.add_argument("--networks-only", action="store_true", help="part 4 only (skip the grid's own checks)")
    ap.add_argument("--grid-only", action="store_true", help="parts 1-3 only (the grid's own checks, no networks)")
    ap.add_argument("--no-week", action="store_true", help="part 4 on the held-out dates only, not the week")
    args = ap.parse_args()
    chosen = args.variants.split(",")
    if unknown := sorted(set(chosen) - set(VARIANTS)):
        raise SystemExit(f"--variants: unknown {', '.join(unknown)}; choose among {', '.join(VARIANTS)}")
    sc = get_scenario(args.scenario)
    grid = build_building(sc, fidelity="grid")
    fields = grid_run_fields(sc, progress=True)
    dates, held = sc.run_dates(), sc.held_out_dates()
    date = args.date or held[-1]
    if date not in held:
        raise SystemExit(f"--date {date} is not a held-out date of {sc.name}: {', '.join(held)}")
    shift_dates = args.shift_dates.split(",") if args.shift_dates else held
    if unknown := [d for d in shift_dates if d not in dates]:
        raise SystemExit(f"--shift-dates: {', '.join(unknown)} not in {sc.name}'s run {dates[0]}..{dates[-1]}")
    fit_dates = fitting_dates(sc)

    def recorded(d: str, centre_cells: int = 0, n_steps: int = STEPS_PER_DAY) -> Trajectory:
        return recorded_date(grid, sc, d, fields[dates.index(d)], args.work, n_steps=n_steps, progress=True,
                             centre_cells=centre_cells)  # fmt: skip

    def compare(label: str, other: Trajectory, ref: Trajectory) -> dict:
        e = other.zone_post - ref.zone_post
        rows = {}
        for b, p in enumerate(POLICY_NAMES):
            c0, c1 = ref.cost_usd[:, b].sum(), other.cost_usd[:, b].sum()
            rows[p] = {"rmse_k": float(np.sqrt((e[:, b] ** 2).mean())), "cost_rel_err": float(c1 / c0 - 1.0)}
            print(f"  {label}, {p}: zone T RMSE {rows[p]['rmse_k']:.3f} K, cost {100 * rows[p]['cost_rel_err']:+.2f}%")
        return rows

    print(f"{sc.name}, full size, on {cpu_model()}", flush=True)
    result: dict = {"scenario": sc.name, "date": date}
    ref = recorded(date)
    field = fields[dates.index(date)]
    if not args.networks_only:
        grid_checks(sc, grid, field, date, ref, compare, result)
        result["start_shift"] = [
            start_sensitivity(sc, grid, fields, dates, shift_dates, recorded, args.work, compare, shift)
            for shift in args.shift
        ]
    if not args.grid_only:
        networks(sc, grid, fields, dates, held, fit_dates, chosen, recorded, args.work, result, not args.no_week)
    print(json.dumps(result, indent=2))


def grid_checks(sc, grid, field: np.ndarray, date: str, ref: Trajectory, compare, result: dict) -> None:
    """Parts 1 and 2: the grid against itself with other seeds, and from its start field flattened."""
    print(f"1. the grid against itself with other shuffle seeds, {date}:", flush=True)
    again = record(grid, sc.date_start_utc(date), field, fit_policies(), STEPS_PER_DAY, seeds=[100, 101, 102, 103])
    result["shuffle_seeds"] = compare("other seeds", again, ref)

    print(f"2. the grid from its start field flattened to node means, {date}:", flush=True)
    cn, zl = cell_nodes(grid.floorplan)
    means = node_means(cn, len(zl), field.reshape(1, -1))[0]
    flat = field.ravel().copy()
    flat[cn >= 0] = means[cn[cn >= 0]]
    air = [p for p in range(len(zl)) if zl[p, 1] in AIR_LAYERS]
    spread = float(np.mean([field.ravel()[cn == p].std() for p in air]))
    print(f"  the start field's air varies by {spread:.2f} K (std within a node, mean over air nodes)")
    flat_run = record(grid, sc.date_start_utc(date), flat.reshape(field.shape), fit_policies(), STEPS_PER_DAY)
    result["flattened_start"] = {"within_node_std_k": spread, **compare("flattened start", flat_run, ref)}


def start_sensitivity(sc, grid, fields, dates, shift_dates, recorded, work, compare, shift: float) -> dict:
    """Part 3: every date of `shift_dates` from its start field warmed by `shift` K, against the grid from the
    field."""
    print(f"3. the grid from its start fields {shift:+g} K, same shuffle seeds, on {len(shift_dates)} dates:")
    rows = []
    for d in shift_dates:
        saved = None if work is None else work / f"grid-{sc.reset_key()}-{d}-{STEPS_PER_DAY}-shift{shift}.npz"
        warmer = fields[dates.index(d)] + np.float32(shift)
        shifted = Trajectory.cached(
            saved, lambda d=d, f=warmer: record(grid, sc.date_start_utc(d), f, fit_policies(), STEPS_PER_DAY)
        )
        rows += [{"date": d, "policy": p, **r} for p, r in compare(d, shifted, recorded(d)).items()]
    rmse, cost = [r["rmse_k"] for r in rows], [abs(r["cost_rel_err"]) for r in rows]
    print(
        f"  zone T RMSE mean {np.mean(rmse):.3f} K, worst {np.max(rmse):.3f} K; |cost| mean "
        f"{100 * np.mean(cost):.2f}%, worst {100 * np.max(cost):.2f}%; {sum(r > 0.05 for r in rmse)} of "
        f"{len(rows)} day-policies beyond 0.05 K"
    )
    return {"shift_k": shift, "rows": rows}


def replayed_rmse(model: ZoneModel, traj: Trajectory, initial: np.ndarray) -> np.ndarray:
    """(B,) zone-temperature RMSE (K) of the network run open loop on the grid's recorded heat and weather."""
    x = model.initial(model.field_to_nodes(initial)[0], traj.heat_w.shape[1])
    sq = np.zeros(traj.heat_w.shape[1])
    for k in range(len(traj.heat_w)):
        x, _, _ = model.advance(x, traj.heat_w[k], traj.outside_k[k])
        sq += ((model.zone_means(x) - traj.zone_post[k]) ** 2).mean(axis=1)
    return np.sqrt(sq / len(traj.heat_w))


def networks(sc, grid, fields, dates, held, fit_dates, chosen, recorded, work, result: dict, with_week: bool) -> None:
    """Part 4: each variant's network, closed loop on the held-out dates and the held-out week."""
    _, zl = cell_nodes(grid.floorplan)
    print(f"4. networks fitted on {len(fit_dates)} dates, closed loop on the {len(held)} held-out dates:", flush=True)
    week = get_scenario(sc.name.replace("-days", "-week"))
    week_start = week.start_local[:10]
    if {"modes", "modes-excitation"} & set(chosen):
        modes = fitted_modes(grid, sc, fields, max(MODES), work, progress=True)
        with_modes = {
            d: recorded_date(grid, sc, d, fields[dates.index(d)], work, modes, progress=True) for d in fit_dates
        }
    result["networks"] = {}
    more_dates = sorted(set(fit_dates) | set(sc.training_dates()[::2]))
    variants = {
        "shipped": [("shipped", 12, 0, 0)],
        "windows": [("3-hour windows", 36, 0, 0)],
        "centre": [("centre nodes", 12, CENTRE_CELLS, 0)],
        "modes": [(f"{m} modes per zone", 12, 0, m) for m in MODES],
        "dates": [(f"fitted on {len(more_dates)} training dates", 12, 0, 0)],
        "excitation": [("with the excitation days", 12, 0, 0)],
        "modes-excitation": [(f"{MODES[0]} modes per zone, with the excitation days", 12, 0, MODES[0])],
    }
    for name, (label, horizon, centre, n_modes) in [(n, v) for n in VARIANTS if n in chosen for v in variants[n]]:
        if name == "dates":
            params = fit(grid, Trajectory.concat([recorded(d) for d in more_dates]), horizon=horizon)
        elif name == "excitation":
            excited = [
                recorded_date(grid, sc, d, fields[dates.index(d)], work, excitation=True, progress=True)
                for d in fit_dates
            ]
            params = fit(grid, Trajectory.concat([recorded(d) for d in fit_dates] + excited), horizon=horizon)
        elif n_modes:
            keep = leading(modes.shape[0] // grid.n_zones, n_modes, grid.n_zones)
            days = [with_modes[d] for d in fit_dates]
            if name == "modes-excitation":
                days += [
                    recorded_date(grid, sc, d, fields[dates.index(d)], work, modes, excitation=True, progress=True)
                    for d in fit_dates
                ]
            data = Trajectory.concat([select_modes(t, t.nodes_pre.shape[-1] - modes.shape[0], keep) for t in days])
            params = fit(grid, data, horizon=horizon, modes=modes[keep])
        else:
            data = Trajectory.concat([recorded(d, centre) for d in fit_dates])
            params = fit(grid, data, horizon=horizon, centre_cells=centre)
        model = ZoneModel.from_params(params, grid.floorplan)
        zone = build_building(sc, fidelity="zone", zone_params=params)
        rows = [
            r
            for d in held
            for r in _check_day(
                zone, recorded(d, centre), sc.date_start_utc(d), fields[dates.index(d)], model, STEPS_PER_DAY
            )  # fmt: skip
        ]
        week_rows = []
        if with_week:
            week_rows = _check_day(zone, recorded(week_start, 0, week.n_steps), week.start_utc,
                                   fields[dates.index(week_start)], model, week.n_steps)  # fmt: skip
        rmse = [r["zone_temp_rmse_k"] for r in rows]
        cost = [abs(r["cost_rel_err"]) for r in rows]
        replayed = np.concatenate([replayed_rmse(model, recorded(d, centre), fields[dates.index(d)]) for d in held])
        week_rmse = [r["zone_temp_rmse_k"] for r in week_rows]
        radius = float(np.abs(np.linalg.eigvals(params.a.toarray())).max())
        result["networks"][label] = {
            "nodes": params.n_nodes,
            "spectral_radius": radius,
            "rmse_mean_k": float(np.mean(rmse)),
            "rmse_max_k": float(np.max(rmse)),
            "cost_abs_err_mean": float(np.mean(cost)),
            "cost_abs_err_max": float(np.max(cost)),
            "within_goal": [sum(r <= 0.05 for r in rmse), sum(c <= 0.01 for c in cost), len(rows)],
            "replayed_rmse_mean_k": float(replayed.mean()),
            "replayed_rmse_max_k": float(replayed.max()),
            "replayed_within_goal": int((replayed <= 0.05).sum()),
            "week_rmse_k": week_rmse,
            "zones_without_modes": len(params.meta.get("zones_without_modes", [])),
        }
        print(
            f"  {label} ({params.n_nodes} nodes, {len(params.meta.get('zones_without_modes', []))} zones without "
            f"modes, spectral radius {radius:.5f}): zone T RMSE mean "
            f"{np.mean(rmse):.3f} K, worst {np.max(rmse):.3f} K; |cost error| mean {100 * np.mean(cost):.2f}%, "
            f"worst {100 * np.max(cost):.2f}%; {sum(r <= 0.05 for r in rmse)} of {len(rows)} day-policies within "
            f"0.05 K, {sum(c <= 0.01 for c in cost)} within 1%; the grid's heat replayed: RMSE mean "
            f"{replayed.mean():.3f} K, worst {replayed.max():.3f} K, {(replayed <= 0.05).sum()} within 0.05 K"
            + (f"; held-out week RMSE {min(week_rmse):.3g}-{max(week_rmse):.3g} K" if week_rmse else ""),
            flush=True,
        )


def leading(per_zone: int, n: int, n_zones: int) -> np.ndarray:
    """Rows of the `n` leading modes of every zone among `per_zone` a zone."""
    return (np.arange(n_zones)[:, None] * per_zone + np.arange(n)[None, :]).ravel()


def select_modes(traj: Trajectory, n_nodes: int, keep: np.ndarray) -> Trajectory:
    """The trajectory with its first `n_nodes` nodes (cell nodes, then any mass nodes) and the modes `keep` only."""
    cols = np.concatenate([np.arange(n_nodes), n_nodes + keep])
    rest = {f: getattr(traj, f) for f in Trajectory.fields()[2:]}
    return Trajectory(nodes_pre=traj.nodes_pre[..., cols], nodes_post=traj.nodes_post[..., cols], **rest)


if __name__ == "__main__":
    main()
