"""Fit and check the zone fidelity of a scenario's plan: `sbdata fit-zone`.

For every scenario given (they must share one plan and physics) the grid fidelity runs one day from
the scenario's reset field and one from a uniform 294 K start under four policies side by side
(schedule, min-action, max-action, and random setpoints held for an hour). Each scenario's zone
network is fitted to its reset-field day (`sbdata.sim.zone_fit.fit`); then both days are re-run at
zone fidelity in closed loop with the same policies and compared with the grid (the 294 K day as a
held-out check): zone-temperature RMSE, daily cost and CO2. Writes one network per scenario,
`zone/<plan_key>-<scenario>.npz`, the report `zone/<plan_key>-report.json` and one
`reset/<reset_key>.npz` per calibrated scenario (its reset field as node temperatures). A day-sampling
scenario is fitted across many days (`run_fit_days`); with `zone_modes` N its network and reset states are
named for it (`Scenario.network_name`, `reset_states_name`: `-modesN`). `run_projection` writes a realistic
day-sampling scenario's projected model (`-projected`) in place of a fitted network.
"""

from __future__ import annotations

import time
from functools import partial
from pathlib import Path

import numpy as np
import scipy.sparse as sp

from sbdata.jsonfiles import write_atomic, write_json
from sbdata.scenarios import STEPS_PER_DAY, Scenario, grid_reset_field
from sbdata.scenarios import build as build_building
from sbdata.sim.simulator import Building, reset, step
from sbdata.sim.thermal.zone_model import ZoneModel, cell_nodes
from sbdata.sim.zone_fit import RecordPolicy, Trajectory, fit, node_residuals, record, residual_modes
from sbdata.simulate import min_action, schedule

POLICY_NAMES = ("schedule", "min-action", "max-action", "random-hourly")
UNIFORM_START_K = 294.0


def fit_policies(seed: int = 0) -> list[RecordPolicy]:
    """The four recording policies, in `POLICY_NAMES` order (native K)."""
    rng = np.random.default_rng(seed)
    hourly = rng.uniform([310.0, 285.0], [355.0, 300.0], size=(10_000, 2))

    def random_hourly(t: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
        return hourly[k // 12, :1].copy(), hourly[k // 12, 1:].copy()

    return [
        lambda t, k: schedule(t),
        lambda t, k: min_action(t),
        lambda t, k: (np.full(1, 355.0), np.full(1, 300.0)),
        random_hourly,
    ]


EXCITATION_SPREADS_K = (1.5, 3.0)  # thermostat-sensor offsets of the identification policies, +- K
EXCITATION_HOURS = 2_000  # hours of draws: runs of up to 83 days


def excitation_policies(n_zones: int, seed: int = 1) -> list[RecordPolicy]:
    """Identification policies, one per `EXCITATION_SPREADS_K`: random supply setpoints held for an hour (as
    random-hourly) and, per zone, a random thermostat-sensor offset held for an hour, uniform in +-spread K.

    Under building-wide setpoints neighbouring zones heat in lockstep, so a fit cannot tell the heat a zone
    gets from its own VAV from the heat its neighbours pass it; with these, neighbours heat independently.
    """
    rng = np.random.default_rng(seed)
    policies = []
    for spread in EXCITATION_SPREADS_K:
        hourly = rng.uniform([310.0, 285.0], [355.0, 300.0], size=(EXCITATION_HOURS, 2))
        offsets = rng.uniform(-spread, spread, size=(EXCITATION_HOURS, n_zones))

        def excite(t: np.ndarray, k: int, hourly=hourly, offsets=offsets) -> tuple[np.ndarray, ...]:
            return hourly[k // 12, :1].copy(), hourly[k // 12, 1:].copy(), offsets[k // 12]

        policies.append(excite)
    return policies


def closed_loop(
    building: Building, start_utc: float, initial, policies: list[RecordPolicy], n_steps: int
) -> dict[str, np.ndarray]:
    """Run `building` with one policy per building: zone temperatures (N, B, Z), cost and CO2 over the run
    (B,), and each step's cost (N, B)."""
    b = len(policies)
    state = reset(building, start_utc, b, initial, seeds=list(range(b)), n_steps=n_steps)
    zones, steps, co2 = [], [], np.zeros(b)
    for k in range(n_steps):
        acts = [p(state.t[i : i + 1], k) for i, p in enumerate(policies)]
        o = step(building, state, np.concatenate([a[0] for a in acts]), np.concatenate([a[1] for a in acts]))
        zones.append(o["zone_temp_post"])
        steps.append(o["electricity_cost_usd"] + o["gas_cost_usd"])
        co2 += o["co2_kg"]
    step_cost = np.stack(steps)
    return {"zone_temp": np.stack(zones), "cost_usd": step_cost.sum(axis=0), "co2_kg": co2, "step_cost_usd": step_cost}


def _recorded_day(sc: Scenario, grid, label: str, initial, work_dir: Path | None, progress: bool) -> Trajectory:
    saved = None if work_dir is None else work_dir / f"grid-{sc.name}-{sc.reset_key()}-{label}.npz"
    return Trajectory.cached(
        saved, lambda: record(grid, sc.start_utc, initial, fit_policies(), sc.n_steps, progress=progress)
    )


def run_fit(scenarios: list[Scenario], out_dir: Path, work_dir: Path | None = None, progress: bool = True) -> dict:
    """Record, fit, check and write (see the module docstring); returns the report.

    Each scenario gets its own network, fitted on the day that starts from its reset field (the
    uncalibrated variant: from 294 K). A calibrated scenario's 294 K day is recorded too and reported
    as a held-out check. work_dir keeps each recorded grid day and reuses it, so a refit does not rerun
    the grid.
    """
    if len({s.plan_key() for s in scenarios}) != 1:
        raise ValueError("fit-zone scenarios must share one plan and physics")
    clock = time.perf_counter()
    (out_dir / "zone").mkdir(parents=True, exist_ok=True)
    (out_dir / "reset").mkdir(parents=True, exist_ok=True)
    report = {"plan_key": scenarios[0].plan_key(), "networks": {}, "days": []}
    for sc in scenarios:
        grid = build_building(sc, fidelity="grid")
        fit_start = ("reset-field", grid_reset_field(sc, progress=progress)) if sc.calibrated else None
        starts = ([fit_start] if fit_start else []) + [("uniform-294K", UNIFORM_START_K)]
        days = [
            (label, initial, _recorded_day(sc, grid, label, initial, work_dir, progress)) for label, initial in starts
        ]
        params = fit(grid, days[0][2], meta={"plan_key": sc.plan_key(), "fitted_on": f"{sc.name}/{days[0][0]}"})
        name = sc.network_name()
        params.save(out_dir / "zone" / f"{name}.npz")
        report["networks"][sc.name] = {"file": f"zone/{name}.npz", "nodes": params.n_nodes, "fitted_on": days[0][0]}
        model = ZoneModel.from_params(params, grid.floorplan)
        if fit_start:
            nodes = model.field_to_nodes(fit_start[1])[0]
            write_atomic(out_dir / "reset" / f"{sc.reset_states_name()}.npz", partial(np.savez_compressed, nodes=nodes))
        zone_building = build_building(sc, fidelity="zone", zone_params=params)
        for i, (label, initial, traj) in enumerate(days):
            init = model.field_to_nodes(initial)[0] if isinstance(initial, np.ndarray) else initial
            zone_run = closed_loop(zone_building, sc.start_utc, init, fit_policies(), sc.n_steps)
            grid_co2 = traj.co2_kg.sum(axis=0)
            for b, policy in enumerate(POLICY_NAMES):
                report["days"].append(
                    {
                        "scenario": sc.name,
                        "start": label,
                        "used_in_fit": i == 0,
                        "policy": policy,
                        **_error_row(zone_run, traj, b),
                        "grid_co2_kg": float(grid_co2[b]),
                        "zone_co2_kg": float(zone_run["co2_kg"][b]),
                        "co2_rel_err": float(zone_run["co2_kg"][b] / grid_co2[b] - 1.0),
                    }
                )
    report["wall_time_s"] = time.perf_counter() - clock
    kinds = {s.reset for s in scenarios if s.calibrated}
    suffix = "" if kinds <= {"conditioned"} else "-" + "-".join(sorted(kinds))
    write_json(out_dir / "zone" / f"{scenarios[0].plan_key()}{suffix}-report.json", report, sort_keys=False)
    return report


FIT_DAYS = 8  # training dates a day-sampling scenario's network is fitted on


def fitting_dates(scenario: Scenario) -> list[str]:
    """The `FIT_DAYS` training dates a day-sampling scenario's network is fitted on, evenly spaced."""
    train = scenario.training_dates()
    return [train[i] for i in sorted(set(np.linspace(0, len(train) - 1, FIT_DAYS).round().astype(int)))]


def _error_row(zone_run: dict, grid_traj: Trajectory, b: int) -> dict:
    """Building `b`'s zone-fidelity run against the grid's: zone-temperature RMSE and max (K), costs ($)."""
    err = zone_run["zone_temp"][:, b] - grid_traj.zone_post[:, b]
    grid_cost = float(grid_traj.cost_usd[:, b].sum())
    return {
        "zone_temp_rmse_k": float(np.sqrt((err**2).mean())),
        "zone_temp_max_abs_k": float(np.abs(err).max()),
        "grid_cost_usd": grid_cost,
        "zone_cost_usd": float(zone_run["cost_usd"][b]),
        "cost_rel_err": float(zone_run["cost_usd"][b] / grid_cost - 1.0),
    }


def _check_day(zone_building, grid_traj: Trajectory, start_utc: float, initial, model, n_steps: int) -> list[dict]:
    """Closed-loop zone-fidelity runs of the fitting policies against a recorded grid day (or week)."""
    init = model.field_to_nodes(initial)[0]
    zone_run = closed_loop(zone_building, start_utc, init, fit_policies(), n_steps)
    err = zone_run["zone_temp"] - grid_traj.zone_post
    rows = []
    for b, policy in enumerate(POLICY_NAMES):
        row = {"policy": policy, **_error_row(zone_run, grid_traj, b)}
        if n_steps > STEPS_PER_DAY:  # a week: the worst of its days too
            days = n_steps // STEPS_PER_DAY
            g = grid_traj.cost_usd[:, b].reshape(days, STEPS_PER_DAY).sum(axis=1)
            z = zone_run["step_cost_usd"][:, b].reshape(days, STEPS_PER_DAY).sum(axis=1)
            e = err[:, b].reshape(days, STEPS_PER_DAY, -1)
            row["worst_day_rmse_k"] = float(np.sqrt((e**2).mean(axis=(1, 2))).max())
            row["worst_day_cost_rel_err"] = float(np.abs(z / g - 1.0).max())
        rows.append(row)
    return rows


SNAPSHOT_EVERY = 12  # steps between the grid snapshots modes come from (an hour)


def fitted_modes(grid: Building, scenario: Scenario, fields: np.ndarray, per_zone: int, work_dir: Path | None,
                 progress: bool = False) -> sp.csr_matrix:  # fmt: skip
    """`per_zone` modes a zone from residual snapshots, every `SNAPSHOT_EVERY` steps, of the grid runs of the
    scenario's fitting dates under the fitting policies (`zone_fit.residual_modes`; cached in work_dir)."""
    saved = None if work_dir is None else work_dir / f"modes-{scenario.reset_key()}-{per_zone}.npz"
    if saved is not None and saved.exists():
        return sp.load_npz(saved)
    cell_node, zl = cell_nodes(grid.floorplan)
    dates = scenario.run_dates()
    n_snaps = len(fitting_dates(scenario)) * (STEPS_PER_DAY // SNAPSHOT_EVERY + 1) * len(fit_policies())
    smallest = int(np.bincount(zl[cell_node[cell_node >= 0], 0]).min())
    if per_zone > min(n_snaps, smallest):
        raise ValueError(
            f"{per_zone} modes a zone: the {n_snaps} snapshots and the smallest zone's {smallest} cells allow at "
            f"most {min(n_snaps, smallest)}"
        )
    snaps = []

    def keep(k: int, f: np.ndarray) -> None:
        if k % SNAPSHOT_EVERY == 0:
            snaps.append(node_residuals(cell_node, len(zl), f))

    for d in fitting_dates(scenario):
        record(grid, scenario.date_start_utc(d), fields[dates.index(d)], fit_policies(), STEPS_PER_DAY,
               progress=progress, snapshot=keep)  # fmt: skip
    modes = residual_modes(cell_node, zl[:, 0], np.concatenate(snaps), per_zone)
    if saved is not None:
        saved.parent.mkdir(parents=True, exist_ok=True)
        write_atomic(saved, lambda f: sp.save_npz(f, modes))
    return modes


def recorded_date(grid: Building, scenario: Scenario, date: str, field: np.ndarray, work_dir: Path | None,
                  modes: sp.csr_matrix | None = None, excitation: bool = False, n_steps: int = STEPS_PER_DAY,
                  progress: bool = False, centre_cells: int = 0) -> Trajectory:  # fmt: skip
    """One date's grid run of `n_steps` from `field` under the fitting policies side by side, or the
    `excitation_policies` with `excitation`; the state carries `modes` if given, and nodes laid out with
    `centre_cells` (`zone_model.cell_nodes`). Cached in work_dir."""
    tag = (
        ("" if centre_cells == 0 else f"-centre{centre_cells}")
        + ("" if modes is None else f"-modes{modes.shape[0] // grid.n_zones}")
        + ("-excitation" if excitation else "")
    )
    saved = None if work_dir is None else work_dir / f"grid-{scenario.reset_key()}-{date}-{n_steps}{tag}.npz"
    policies = excitation_policies(grid.n_zones) if excitation else fit_policies()
    start = scenario.date_start_utc(date)
    return Trajectory.cached(
        saved,
        lambda: record(
            grid, start, field, policies, n_steps, progress=progress, modes=modes, centre_cells=centre_cells
        ),
    )


def _run_recorder(grid: Building, scenario: Scenario, fields: np.ndarray, work_dir: Path | None, progress: bool):
    """`recorded(date, n_steps=STEPS_PER_DAY, **kw)`: `recorded_date` of a run date, from that date's field."""
    dates = scenario.run_dates()

    def recorded(date: str, n_steps: int = STEPS_PER_DAY, **kw) -> Trajectory:
        return recorded_date(grid, scenario, date, fields[dates.index(date)], work_dir, n_steps=n_steps,
                             progress=progress, **kw)  # fmt: skip

    return recorded


def _write_states(out_dir: Path, scenario: Scenario, states: np.ndarray) -> None:
    """Make `out_dir`'s zone/ and reset/ and write the scenario's reset states (every run date's) atomically."""
    (out_dir / "zone").mkdir(parents=True, exist_ok=True)
    (out_dir / "reset").mkdir(parents=True, exist_ok=True)
    write_atomic(out_dir / "reset" / f"{scenario.reset_states_name()}.npz", partial(np.savez_compressed, nodes=states))


def run_fit_days(scenario: Scenario, week: Scenario | None, out_dir: Path, work_dir: Path | None = None,
                 progress: bool = True, excitation: bool = False) -> dict:  # fmt: skip
    """Fit a day-sampling scenario's network across `FIT_DAYS` of its training dates, then check it against
    the grid on every held-out date and, with `week`, on the whole week after them (held out).

    scenario.zone_modes > 0: the state carries that many modes a zone (`fitted_modes`), which takes a second
    grid run of every fitting date, for the snapshots; the network is written without the modes' cell
    weights (its reset states are stored with it; the weights stay in work_dir). excitation: every fitting
    date is recorded once more under the `excitation_policies` and fitted with the rest (the checks use the
    fitting policies only)."""
    from sbdata.scenarios import grid_run_fields

    clock = time.perf_counter()
    grid = build_building(scenario, fidelity="grid")
    fields = grid_run_fields(scenario, progress=progress)
    fit_dates = fitting_dates(scenario)

    recorded = _run_recorder(grid, scenario, fields, work_dir, progress)

    meta = {"plan_key": scenario.plan_key(), "fitted_on": f"{scenario.name}/{','.join(fit_dates)}"}
    modes_per_zone, modes = scenario.zone_modes, None
    if modes_per_zone:
        modes = fitted_modes(grid, scenario, fields, modes_per_zone, work_dir, progress)
        meta["modes_per_zone"] = modes_per_zone
    data = [recorded(d, modes=modes) for d in fit_dates]
    if excitation:
        data += [recorded(d, modes=modes, excitation=True) for d in fit_dates]
        meta["excitation_spreads_k"] = list(EXCITATION_SPREADS_K)
    params = fit(grid, Trajectory.concat(data), meta=meta, modes=modes)
    name = scenario.network_name()
    model = ZoneModel.from_params(params, grid.floorplan)
    _write_states(out_dir, scenario, model.field_to_nodes(fields))
    params.save(out_dir / "zone" / f"{name}.npz", modes_matrix=False)  # resets are stored states (above)
    zone_building = build_building(scenario, fidelity="zone", zone_params=params)
    report = {"scenario": scenario.name, "network": f"zone/{name}.npz", "fit_dates": fit_dates, "nodes": params.n_nodes,
              "modes_per_zone": modes_per_zone, "excitation": excitation,
              "zones_without_modes": params.meta.get("zones_without_modes", []), "days": []}  # fmt: skip
    report |= _checked(zone_building, model, scenario, week, fit_dates, fields, recorded)
    report["wall_time_s"] = time.perf_counter() - clock
    write_json(out_dir / "zone" / f"{name}-report.json", report, sort_keys=False)
    return report


def _checked(zone_building, model, scenario: Scenario, week: Scenario | None, fit_dates: list[str],
             fields: np.ndarray, recorded) -> dict:  # fmt: skip
    """The closed-loop checks of a days model against the grid: every fitting and held-out date ("days") and,
    with `week`, the week after them ("week")."""
    dates = scenario.run_dates()
    out: dict = {"days": []}
    for date in fit_dates + scenario.held_out_dates():
        rows = _check_day(zone_building, recorded(date), scenario.date_start_utc(date), fields[dates.index(date)],
                          model, STEPS_PER_DAY)  # fmt: skip
        for row in rows:
            out["days"].append({"date": date, "used_in_fit": date in fit_dates, **row})
    if week is not None:
        start = week.start_local[:10]
        rows = _check_day(zone_building, recorded(start, week.n_steps), week.start_utc, fields[dates.index(start)],
                          model, week.n_steps)  # fmt: skip
        out["week"] = {"scenario": week.name, "start": start, "rows": rows}
    return out


PROJECTION_MODES = 2  # modes a zone in the shipped projected models (docs/validation.md)
PROJECTION_WALLS = "pairs"  # their interior walls: a node per zone and the zone nearest across the wall


def run_projection(scenario: Scenario, week: Scenario | None, out_dir: Path, work_dir: Path | None = None,
                   progress: bool = True) -> dict:  # fmt: skip
    """Build a realistic day-sampling scenario's projected model (`sbdata.sim.thermal.projection`: the grid's
    direct solve on the network's nodes, walls by zone pair and `PROJECTION_MODES` modes a zone from the
    fitting dates' snapshots), write it and its reset states (every run date's field as a state), and check
    it against the grid as `run_fit_days` checks a network. No number in it is fitted: the fitting dates
    only give the modes their shapes."""
    from sbdata.scenarios import grid_run_fields
    from sbdata.sim.thermal.projection import project

    if scenario.zone_model != "projected":
        raise ValueError(f"{scenario.name}: a projected model is written for zone_model 'projected'")
    clock = time.perf_counter()
    grid = build_building(scenario, fidelity="grid")
    fields = grid_run_fields(scenario, progress=progress)
    fit_dates = fitting_dates(scenario)

    recorded = _run_recorder(grid, scenario, fields, work_dir, progress)

    modes = fitted_modes(grid, scenario, fields, PROJECTION_MODES, work_dir, progress)
    meta = {"plan_key": scenario.plan_key(), "modes_from": f"{scenario.name}/{','.join(fit_dates)}",
            "modes_per_zone": PROJECTION_MODES, "walls": PROJECTION_WALLS}  # fmt: skip
    model = project(grid.thermal, modes=modes, walls=PROJECTION_WALLS, meta=meta)
    name = scenario.network_name()
    _write_states(out_dir, scenario, model.field_to_nodes(fields))
    model.save(out_dir / "zone" / f"{name}.npz")
    zone_building = build_building(scenario, fidelity="zone", zone_params=model)
    report = {"scenario": scenario.name, "network": f"zone/{name}.npz", "model": "projected", "fit_dates": fit_dates,
              "nodes": model.n, "modes_per_zone": PROJECTION_MODES, "walls": PROJECTION_WALLS}  # fmt: skip
    report |= _checked(zone_building, model, scenario, week, fit_dates, fields, recorded)
    report["wall_time_s"] = time.perf_counter() - clock
    write_json(out_dir / "zone" / f"{name}-report.json", report, sort_keys=False)
    return report


def days_table(report: dict) -> str:
    """A days fit's report as Markdown: each checked date (fitted or held out) and the held-out week,
    per policy: zone-temperature RMSE (K) and daily cost error against the grid."""
    lines = [
        "| date | | policy | zone T RMSE K | max abs K | grid $ | zone $ | cost error |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for d in report["days"]:
        lines.append(
            f"| {d['date']} | {'fitted' if d['used_in_fit'] else 'held out'} | {d['policy']} | "
            f"{d['zone_temp_rmse_k']:.3f} | {d['zone_temp_max_abs_k']:.2f} | {d['grid_cost_usd']:.2f} | "
            f"{d['zone_cost_usd']:.2f} | {100 * d['cost_rel_err']:+.2f}% |"
        )
    week = report.get("week")
    if week:
        for r in week["rows"]:
            lines.append(
                f"| week from {week['start']} | held out | {r['policy']} | {r['zone_temp_rmse_k']:.3f} "
                f"(worst day {r['worst_day_rmse_k']:.3f}) | {r['zone_temp_max_abs_k']:.2f} | "
                f"{r['grid_cost_usd']:.2f} | {r['zone_cost_usd']:.2f} | {100 * r['cost_rel_err']:+.2f}% (worst day "
                f"{100 * r['worst_day_cost_rel_err']:.2f}%) |"
            )
    return "\n".join(lines)
