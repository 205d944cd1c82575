"""Fit and check the zone fidelity of a scenario's plan: `sbdata fit-zone`.

For every scenario given (they must share one plan and physics) the grid fidelity runs one day from
the scenario's reset field and one from a uniform 294 K start under four policies side by side
(schedule, min-action, max-action, and random setpoints held for an hour). The zone network is fitted
to all of those trajectories (`sbdata.sim.zone_fit.fit`), then each day is re-run at zone fidelity in
closed loop with the same policies, and compared with the grid: zone-temperature RMSE, daily cost
and CO2. Writes `<plan_key>.npz` (the network), one `reset/<reset_key>.npz` per calibrated scenario
(its reset field as node temperatures) and `fit-report.json`.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np

from sbdata.scenarios import Scenario, grid_reset_field
from sbdata.scenarios import build as build_building
from sbdata.sim.simulator import Building, reset, step
from sbdata.sim.zone_fit import RecordPolicy, Trajectory, fit, record
from sbdata.sim.zone_model import ZoneModel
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


def closed_loop(
    building: Building, start_utc: float, initial, policies: list[RecordPolicy], n_steps: int
) -> dict[str, np.ndarray]:
    """Run `building` with one policy per building; zone temperatures (N, B, Z), cost and CO2 per day (B,)."""
    b = len(policies)
    state = reset(building, start_utc, b, initial, seeds=list(range(b)), n_steps=n_steps)
    zones, cost, co2 = [], np.zeros(b), np.zeros(b)
    for k in range(n_steps):
        acts = [p(state.t[i : i + 1], k) for i, p in enumerate(policies)]
        o = step(building, state, np.concatenate([a[0] for a in acts]), np.concatenate([a[1] for a in acts]))
        zones.append(o["zone_temp_post"])
        cost += o["electricity_cost_usd"] + o["gas_cost_usd"]
        co2 += o["co2_kg"]
    return {"zone_temp": np.stack(zones), "cost_usd": cost, "co2_kg": co2}


def run_fit(scenarios: list[Scenario], out_dir: Path, work_dir: Path | None = None, progress: bool = True) -> dict:
    """Record, fit, check and write (see the module docstring); returns the report.

    work_dir: keeps each recorded grid day as `.npz` and reuses it when present, so a refit does not
    rerun the grid.
    """
    if len({s.plan_key() for s in scenarios}) != 1:
        raise ValueError("fit-zone scenarios must share one plan and physics")
    clock = time.perf_counter()
    grid = build_building(scenarios[0], fidelity="grid")
    policies = fit_policies()
    days = []
    for sc in scenarios:
        starts = [("reset-field", grid_reset_field(sc, progress=progress))] if sc.calibrated else []
        starts.append(("uniform-294K", UNIFORM_START_K))
        scenario_grid = build_building(sc, fidelity="grid")
        for label, initial in starts:
            saved = None if work_dir is None else work_dir / f"grid-{sc.name}-{sc.reset_key()}-{label}.npz"
            if saved is not None and saved.exists():
                with np.load(saved) as d:
                    traj = Trajectory(**{f: d[f] for f in Trajectory.fields()})
            else:
                traj = record(scenario_grid, sc.start_utc, initial, policies, sc.n_steps, progress=progress)
                if saved is not None:
                    saved.parent.mkdir(parents=True, exist_ok=True)
                    np.savez(saved, **{f: getattr(traj, f) for f in Trajectory.fields()})
            days.append((sc, label, initial, traj))
    params = fit(grid, Trajectory.concat([d[3] for d in days]), meta={"plan_key": scenarios[0].plan_key()})

    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / "reset").mkdir(exist_ok=True)
    params.save(out_dir / f"{scenarios[0].plan_key()}.npz")
    model = ZoneModel.from_params(params, grid.floorplan)
    report = {"plan_key": scenarios[0].plan_key(), "nodes": params.n_nodes, "days": []}
    for sc, label, initial, traj in days:
        if label == "reset-field":
            nodes = model.field_to_nodes(initial)[0]
            np.savez_compressed(out_dir / "reset" / f"{sc.reset_key()}.npz", nodes=nodes)
        zone_building = build_building_with(sc, params)
        init = model.field_to_nodes(initial)[0] if isinstance(initial, np.ndarray) else initial
        zone_run = closed_loop(zone_building, sc.start_utc, init, policies, sc.n_steps)
        grid_run = {
            "zone_temp": traj.zone_post,
            "cost_usd": traj.cost_usd.sum(axis=0),
            "co2_kg": traj.co2_kg.sum(axis=0),
        }
        err = zone_run["zone_temp"] - grid_run["zone_temp"]
        for i, name in enumerate(POLICY_NAMES):
            report["days"].append(
                {
                    "scenario": sc.name,
                    "start": label,
                    "policy": name,
                    "zone_temp_rmse_k": float(np.sqrt((err[:, i] ** 2).mean())),
                    "zone_temp_max_abs_k": float(np.abs(err[:, i]).max()),
                    "grid_cost_usd": float(grid_run["cost_usd"][i]),
                    "zone_cost_usd": float(zone_run["cost_usd"][i]),
                    "cost_rel_err": float(zone_run["cost_usd"][i] / grid_run["cost_usd"][i] - 1.0),
                    "grid_co2_kg": float(grid_run["co2_kg"][i]),
                    "zone_co2_kg": float(zone_run["co2_kg"][i]),
                    "co2_rel_err": float(zone_run["co2_kg"][i] / grid_run["co2_kg"][i] - 1.0),
                }
            )
    report["wall_time_s"] = time.perf_counter() - clock
    (out_dir / "fit-report.json").write_text(json.dumps(report, indent=2) + "\n")
    return report


def build_building_with(scenario: Scenario, params) -> Building:
    """The scenario's zone-fidelity building with `params` (before they are installed anywhere)."""
    from sbdata.sim.physics import Physics
    from sbdata.sim.simulator import make_building

    return make_building(
        scenario.plan(), scenario.weather(), Physics.named(scenario.physics), fidelity="zone", zone_params=params
    )
