"""Open-loop policies from hourly setpoint tables: the searched floor's 24 (water, air) pairs by local hour."""

from __future__ import annotations

from datetime import date

import numpy as np

from sbdata.policies.rules import TIME_ZONE, Bounds, Policy
from sbdata.sim.inputs.clock import local_fields


def hourly_policy(water_k: np.ndarray, air_k: np.ndarray, bounds: Bounds) -> Policy:
    """The same (24,) hourly native setpoints (K) every day, by US/Pacific local hour, as actions for `bounds`."""
    actions = bounds.to_action(np.asarray(water_k, np.float64), np.asarray(air_k, np.float64))  # (24, 2)

    def policy(obs: np.ndarray, t_utc: np.ndarray) -> np.ndarray:
        return actions[local_fields(np.asarray(t_utc, np.float64), TIME_ZONE)["hour"]]

    return policy


def dated_hourly_policy(table: dict[str, tuple], bounds: Bounds, missing: str = "") -> Policy:
    """Per local date, its own 24 hourly native setpoints: `table[date] = (water_k, air_k)`; a date not in
    `table` raises a ValueError that ends with `missing` (how to get it)."""
    actions = {
        date.fromisoformat(d).toordinal(): bounds.to_action(np.asarray(w, np.float64), np.asarray(a, np.float64))
        for d, (w, a) in table.items()
    }

    def policy(obs: np.ndarray, t_utc: np.ndarray) -> np.ndarray:
        f = local_fields(np.asarray(t_utc, np.float64), TIME_ZONE)
        gaps = sorted({int(o) for o in f["ordinal"]} - set(actions))
        if gaps:
            raise ValueError(f"no searched floor for {date.fromordinal(gaps[0]).isoformat()}{missing}")
        return np.stack([actions[int(o)][h] for o, h in zip(f["ordinal"], f["hour"], strict=True)])

    return policy
