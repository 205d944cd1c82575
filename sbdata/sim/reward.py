"""sbsim's 3C regret reward (spec §7): productivity regret C1, energy cost C2, carbon C3."""

from __future__ import annotations

import numpy as np

from sbdata.sim.config import RewardConfig


def zone_productivity(
    zone_temp: np.ndarray, heating_sp: np.ndarray, cooling_sp: np.ndarray, cfg: RewardConfig
) -> np.ndarray:
    """Productivity per person-hour ($/h) for each zone temperature (B, Z) and window (B,)."""
    lo, hi = heating_sp[:, None], cooling_sp[:, None]
    p_max, d, kappa = cfg.max_productivity_per_hour, cfg.productivity_midpoint_delta_k, cfg.productivity_decay_stiffness
    if not ((zone_temp < lo) | (zone_temp > hi)).any():  # everyone inside the window: no exponentials needed
        return np.full(zone_temp.shape, p_max)
    below = p_max / (1.0 + np.exp(-kappa * (zone_temp - (lo - d))))
    above = p_max * (1.0 - 1.0 / (1.0 + np.exp(-kappa * (zone_temp - (hi + d)))))
    return np.where(zone_temp < lo, below, np.where(zone_temp > hi, above, p_max))


def productivity_regret(
    zone_temp: np.ndarray,
    occupancy: np.ndarray,
    heating_sp: np.ndarray,
    cooling_sp: np.ndarray,
    dt_s: float,
    cfg: RewardConfig,
) -> tuple[np.ndarray, np.ndarray]:
    """(C1 in [-1, 0], productivity in $ floored at P_min per person) for each building."""
    hours = dt_s / 3600.0
    people = occupancy.sum(axis=1)
    actual = (zone_productivity(zone_temp, heating_sp, cooling_sp, cfg) * occupancy * hours).sum(axis=1)
    best = cfg.max_productivity_per_hour * people * hours
    worst = cfg.min_productivity_per_hour * people * hours
    actual = np.maximum(actual, worst)
    span = np.where(people > 0, best - worst, 1.0)
    c1 = np.where(people > 0, (actual - worst) / span - 1.0, 0.0)
    return c1, actual


def regret_reward(
    c1: np.ndarray, c2: np.ndarray, c3: np.ndarray, occupancy: np.ndarray, cfg: RewardConfig
) -> np.ndarray:
    """r = (w_p C1 - w_e C2 - w_c C3) / (w_p + w_e + w_c), in [-1, 0], for each building (B,).

    With `cfg.unoccupied_weights`, a building with no occupants (`occupancy` (B, Z) all 0) uses those.
    """
    wp, we, wc = cfg.productivity_weight, cfg.energy_cost_weight, cfg.carbon_emission_weight
    r = (wp * c1 - we * c2 - wc * c3) / (wp + we + wc)
    if cfg.unoccupied_weights is None:
        return r
    up, ue, uc = cfg.unoccupied_weights
    return np.where(occupancy.any(axis=1), r, (up * c1 - ue * c2 - uc * c3) / (up + ue + uc))
