"""Why a trained policy stops above the floor: its day of actions set beside the floor's, as pure functions over arrays.

`sbdata study residual MODEL` (`sbdata.study.residual_day`) rolls the evaluation day out with a SAC model's
deterministic action, samples its stochastic policy at the day's states, reruns the day with one dimension
swapped for the floor's, and hands the arrays to the functions here:

- `to_native`: actions in [-1, 1] as native setpoints (K) for the scenario's bounds;
- `saturation`: the share of steps (or samples) whose action is within 1% of a bound (|a| >= 0.99), per
  dimension, at the low and the high bound, and at the floor's own bound where the floor sits at one;
- `distance`: the action's distance from the floor's, per dimension, in K and in action units, over the day
  and by local hour;
- `swap_decomposition`: which dimension costs the gap, from four days (the policy's, the floor's, and each with
  one dimension the floor's); the parts add up to the gap by construction (the interaction is what is left);
- `summarise` and `markdown`: the figures of one diagnosis, as JSON-ready data and a short table.
"""

from __future__ import annotations

import numpy as np

DIMENSIONS = ("water", "air")  # action 0: supply-water setpoint; 1: AHU supply-air heating setpoint
THRESHOLD = 0.99  # within 1% of a bound: |a| >= 0.99
SWAPS = ("policy", "floor", "policy_water_floor_air", "floor_water_policy_air")  # the four days of the swap


def to_native(actions: np.ndarray, water_bounds_k, air_bounds_k) -> np.ndarray:
    """Actions (..., 2) in [-1, 1] as native setpoints (K): -1 the low bound, +1 the high, linear between."""
    a = np.asarray(actions, np.float64)
    lo = np.array([water_bounds_k[0], air_bounds_k[0]], np.float64)
    hi = np.array([water_bounds_k[1], air_bounds_k[1]], np.float64)
    return lo + (a + 1.0) * (hi - lo) / 2.0


def half_ranges_k(water_bounds_k, air_bounds_k) -> np.ndarray:
    """Kelvin per action unit, per dimension (half of each bound's range)."""
    return np.array([water_bounds_k[1] - water_bounds_k[0], air_bounds_k[1] - air_bounds_k[0]], np.float64) / 2.0


def _shares(mask: np.ndarray) -> list[float]:
    """Per dimension, the share of True in a (..., 2) mask, over every leading axis."""
    m = np.asarray(mask, bool).reshape(-1, 2)
    return [float(v) for v in m.mean(axis=0)] if len(m) else [None, None]


def saturation(actions: np.ndarray, floor_actions: np.ndarray | None = None, threshold: float = THRESHOLD) -> dict:
    """The share of actions (T, 2) or samples (T, K, 2) within 1% of a bound, per dimension.

    "at_bound": |a| >= threshold; "at_low" / "at_high": a <= -threshold / a >= threshold. With `floor_actions`
    (T, 2): "floor_at_bound", the share of steps where the floor's action is at a bound, and "at_floor_bound",
    the share of those steps whose action is at the same bound (None where the floor is never at one).
    """
    a = np.asarray(actions, np.float64)
    out = {
        "threshold": threshold,
        "at_bound": _shares(np.abs(a) >= threshold),
        "at_low": _shares(a <= -threshold),
        "at_high": _shares(a >= threshold),
    }
    if floor_actions is not None:
        f = np.asarray(floor_actions, np.float64)
        if a.ndim == 3:  # samples: each of a step's samples against that step's floor
            f = np.broadcast_to(f[:, None, :], a.shape)
        f_at = np.abs(f) >= threshold
        same = f_at & (np.sign(a) == np.sign(f)) & (np.abs(a) >= threshold)
        n = f_at.reshape(-1, 2).sum(axis=0)
        hits = same.reshape(-1, 2).sum(axis=0)
        out["floor_at_bound"] = _shares(f_at)
        out["at_floor_bound"] = [float(h / k) if k else None for h, k in zip(hits, n, strict=True)]
    return out


def hourly_means(values: np.ndarray, hours: np.ndarray) -> list[list[float] | None]:
    """The mean of `values` (T, 2) over the steps of each local hour 0..23 (None for an hour with no step)."""
    v = np.asarray(values, np.float64)
    h = np.asarray(hours, int)
    return [v[h == hour].mean(axis=0).tolist() if np.any(h == hour) else None for hour in range(24)]


def _stats(x: np.ndarray) -> dict:
    """Per dimension of x (T, 2): mean, mean |x|, RMS and max |x|."""
    x = np.asarray(x, np.float64)
    return {
        "mean": x.mean(axis=0).tolist(),
        "mean_abs": np.abs(x).mean(axis=0).tolist(),
        "rms": np.sqrt(np.mean(x**2, axis=0)).tolist(),
        "max_abs": np.abs(x).max(axis=0).tolist(),
    }


def distance(actions: np.ndarray, floor_actions: np.ndarray, water_bounds_k, air_bounds_k, hours=None) -> dict:
    """The action's distance from the floor's (action minus floor), per step and summarised, in action units and
    in K; `hours` (T,) adds the mean of each local hour."""
    d_action = np.asarray(actions, np.float64) - np.asarray(floor_actions, np.float64)
    d_k = to_native(actions, water_bounds_k, air_bounds_k) - to_native(floor_actions, water_bounds_k, air_bounds_k)
    out = {"action": _stats(d_action), "k": _stats(d_k)}
    if hours is not None:
        out["hourly_k"] = hourly_means(d_k, hours)
        out["hourly_action"] = hourly_means(d_action, hours)
    return out


def swap_decomposition(costs: dict) -> dict:
    """Which dimension costs the gap, from the four days' costs (USD) named by `SWAPS`.

    gap = policy - floor. Holding the floor's air, the policy's water costs water = policy_water_floor_air - floor;
    holding the floor's water, its air costs air = floor_water_policy_air - floor; interaction = gap - water - air,
    so water + air + interaction = gap exactly. The other order, each dimension's share with the policy's own
    other dimension in place: water_given_policy_air = policy - floor_water_policy_air (= water + interaction, and
    with air it adds up to the gap) and air_given_policy_water = policy - policy_water_floor_air (= air + interaction).
    """
    missing = [k for k in SWAPS if k not in costs]
    if missing:
        raise ValueError(f"swap_decomposition needs the costs of {list(SWAPS)}; missing {missing}")
    c = {k: float(costs[k]) for k in SWAPS}
    gap = c["policy"] - c["floor"]
    water = c["policy_water_floor_air"] - c["floor"]
    air = c["floor_water_policy_air"] - c["floor"]
    return {
        "costs_usd": c,
        "gap_usd": gap,
        "water_usd": water,
        "air_usd": air,
        "interaction_usd": gap - water - air,
        "water_given_policy_air_usd": c["policy"] - c["floor_water_policy_air"],
        "air_given_policy_water_usd": c["policy"] - c["policy_water_floor_air"],
        "water_share_of_gap": water / gap if gap else None,
        "air_share_of_gap": air / gap if gap else None,
    }


def summarise(
    actions: np.ndarray,
    floor_actions: np.ndarray,
    samples: np.ndarray | None,
    hours: np.ndarray,
    water_bounds_k,
    air_bounds_k,
    costs: dict,
    threshold: float = THRESHOLD,
) -> dict:
    """Every figure of one diagnosis: the day's actions (T, 2) beside the floor's (T, 2), the stochastic policy's
    samples at the same states (T, K, 2, or None), the local hours (T,) and the four days' costs (`SWAPS`)."""
    a, f = np.asarray(actions, np.float64), np.asarray(floor_actions, np.float64)
    if a.shape != f.shape or a.ndim != 2 or a.shape[1] != 2:
        raise ValueError(f"actions {a.shape} and floor actions {f.shape} must both be (steps, 2)")
    native, floor_native = to_native(a, water_bounds_k, air_bounds_k), to_native(f, water_bounds_k, air_bounds_k)
    out = {
        "dimensions": list(DIMENSIONS),
        "steps": len(a),
        "bounds_k": {"water": list(map(float, water_bounds_k)), "air": list(map(float, air_bounds_k))},
        "k_per_action_unit": half_ranges_k(water_bounds_k, air_bounds_k).tolist(),
        "setpoints_k": {
            "mean": native.mean(axis=0).tolist(),
            "min": native.min(axis=0).tolist(),
            "max": native.max(axis=0).tolist(),
        },  # fmt: skip
        "floor_setpoints_k": {
            "mean": floor_native.mean(axis=0).tolist(),
            "min": floor_native.min(axis=0).tolist(),
            "max": floor_native.max(axis=0).tolist(),
        },  # fmt: skip
        "distance": distance(a, f, water_bounds_k, air_bounds_k, hours),
        "deterministic_saturation": saturation(a, f, threshold),
        "sampled_saturation": None if samples is None else saturation(samples, f, threshold),
        "samples_per_step": None if samples is None else int(np.asarray(samples).shape[1]),
        "swap": swap_decomposition(costs),
    }
    return out


def per_step(actions, floor_actions, hours, t_utc, water_bounds_k, air_bounds_k, samples=None, threshold=THRESHOLD):
    """The per-step rows: local hour, UTC time, the action and the floor's (units and K), their difference in K,
    and the share of the step's samples at a bound per dimension."""
    a, f = np.asarray(actions, np.float64), np.asarray(floor_actions, np.float64)
    native, floor_native = to_native(a, water_bounds_k, air_bounds_k), to_native(f, water_bounds_k, air_bounds_k)
    rows = []
    for i in range(len(a)):
        row = {
            "step": i,
            "hour": int(hours[i]),
            "t_utc": float(t_utc[i]),
            "action": a[i].tolist(),
            "floor_action": f[i].tolist(),
            "setpoints_k": native[i].tolist(),
            "floor_setpoints_k": floor_native[i].tolist(),
            "distance_k": (native[i] - floor_native[i]).tolist(),
        }
        if samples is not None:
            row["sampled_at_bound"] = (np.abs(np.asarray(samples[i], np.float64)) >= threshold).mean(axis=0).tolist()
        rows.append(row)
    return rows


def _pair(values, fmt: str = "{:.3f}") -> str:
    return " / ".join("n/a" if v is None else fmt.format(v) for v in values)


def markdown(report: dict) -> str:
    """A short table of one diagnosis (`summarise`'s figures under report["summary"], with report's labels)."""
    s = report["summary"]
    sw = s["swap"]
    c = sw["costs_usd"]
    det, smp = s["deterministic_saturation"], s["sampled_saturation"]
    floor = c["floor"]

    def pct(x):
        return f"{100.0 * x:.1f}%"

    lines = [
        f"**{report.get('model', 'policy')}** on {report.get('scenario', '?')} (evaluation seed "
        f"{report.get('evaluation_seed', '?')}; floor: {report.get('floor_policy', '?')})",
        "",
        "| figure | water | air |",
        "|---|---|---|",
        f"| bounds K | {s['bounds_k']['water'][0]:g}–{s['bounds_k']['water'][1]:g} | "
        f"{s['bounds_k']['air'][0]:g}–{s['bounds_k']['air'][1]:g} |",
        f"| setpoint K, mean (min–max) | {s['setpoints_k']['mean'][0]:.2f} ({s['setpoints_k']['min'][0]:.2f}–"
        f"{s['setpoints_k']['max'][0]:.2f}) | {s['setpoints_k']['mean'][1]:.2f} ({s['setpoints_k']['min'][1]:.2f}–"
        f"{s['setpoints_k']['max'][1]:.2f}) |",
        f"| floor's setpoint K, mean | {s['floor_setpoints_k']['mean'][0]:.2f} | "
        f"{s['floor_setpoints_k']['mean'][1]:.2f} |",
        "| minus the floor's, mean K (mean abs; max abs) | "
        + " | ".join(
            f"{s['distance']['k']['mean'][j]:+.2f} ({s['distance']['k']['mean_abs'][j]:.2f}; "
            f"{s['distance']['k']['max_abs'][j]:.2f})"
            for j in range(2)
        )
        + " |",
        "| minus the floor's, mean action units (mean abs) | "
        + " | ".join(
            f"{s['distance']['action']['mean'][j]:+.4f} ({s['distance']['action']['mean_abs'][j]:.4f})"
            for j in range(2)
        )
        + " |",
        f"| deterministic action within 1% of a bound | {pct(det['at_bound'][0])} | {pct(det['at_bound'][1])} |",
        f"| ... at the floor's bound, where the floor is at one | {_pair([det['at_floor_bound'][0]], '{:.1%}')} | "
        f"{_pair([det['at_floor_bound'][1]], '{:.1%}')} |",
    ]
    if smp is not None:
        lines.append(
            f"| sampled actions within 1% of a bound ({s['samples_per_step']} a step) | {pct(smp['at_bound'][0])} | "
            f"{pct(smp['at_bound'][1])} |"
        )
    lines += [
        "",
        "| day | cost $ | minus the floor $ |",
        "|---|---|---|",
        f"| floor | {floor:.2f} | |",
        f"| policy | {c['policy']:.2f} | {sw['gap_usd']:+.2f} |",
        f"| policy's water, floor's air | {c['policy_water_floor_air']:.2f} | {sw['water_usd']:+.2f} |",
        f"| floor's water, policy's air | {c['floor_water_policy_air']:.2f} | {sw['air_usd']:+.2f} |",
        f"| interaction (gap − water − air) | | {sw['interaction_usd']:+.2f} |",
    ]
    return "\n".join(lines) + "\n"
