"""Behaviour policies: batched maps from observations (and the env clock) to actions in [-1, 1].

A policy is called as `policy(obs (B, F), t_utc (B,))` and returns actions (B, 2) in [-1, 1]: index 0
the supply-water setpoint, index 1 the AHU supply-air heating setpoint, mapped onto `Bounds`. The
env clock `t_utc` is the documented `info["time_utc"]` of the previous step (the reset time first).
`make_policy(name, ...)` builds one by its stable name (`POLICIES`).
"""

from __future__ import annotations

from sbdata.policies.hourly import dated_hourly_policy, hourly_policy
from sbdata.policies.rules import Bounds, Policy, constant, min_action, schedule, schedule_sbsim
from sbdata.policies.stochastic import mixture, noisy, random_uniform

POLICIES = {
    "schedule": "weekdays 06:00-19:00 US/Pacific 350 K water / 292 K air, else 315 K / 285 K",
    "schedule-sbsim": "the same setpoints with the hours sbsim's notebook policy really uses (06:00-16:59 PDT)",
    "min-action": "both setpoints at the bottom of their range: action (-1, -1)",
    "random": "actions uniform in [-1, 1], seeded",
    "constant": "fixed native setpoints water_k, air_k (K)",
    "sac": "the trained SAC behaviour policy (policies/sac-sb1-summer-v1), deterministic",
    "sac-stochastic": "the same SAC policy, sampling its squashed Gaussian (seeded)",
    "floor": "the scenario's searched energy floor (`sbdata floor-search`): 24 hourly setpoint pairs, the cheapest "
    "found with comfort no worse than the schedule's",
}
"""Stable policy names and what they do; `noisy` and `mixture` wrap these (see `make_policy`)."""
SAC_POLICIES = ("sac", "sac-stochastic")
"""The policies that act through the trained SAC checkpoint (torch, whose CPU kernels round differently
per instruction set)."""


def make_policy(
    name: str,
    bounds: Bounds | None = None,
    seed: int = 0,
    utc_offset_h: float = -7.0,
    water_k: float | None = None,
    air_k: float | None = None,
    noise_sigma: float | None = None,
    config=None,
) -> Policy:
    """The policy `name`, optionally with Gaussian action noise `noise_sigma` (seeded by `seed`).

    `config` (an `EnvConfig`) names the scenario whose searched floor "floor" runs (its `searched_floors()`).
    Raises `ValueError` naming the known policies for an unknown name, and for missing or stray options.
    """
    bounds = bounds or Bounds()
    if name not in POLICIES:
        raise ValueError(f"unknown policy {name!r}: known policies are {', '.join(POLICIES)}")
    if (water_k is not None or air_k is not None) and name != "constant":
        raise ValueError(f"water_k / air_k only apply to policy 'constant', not {name!r}")
    if name == "schedule":
        base = schedule(bounds)
    elif name == "schedule-sbsim":
        base = schedule_sbsim(bounds, utc_offset_h)
    elif name == "min-action":
        base = min_action(bounds)
    elif name == "random":
        base = random_uniform(seed)
    elif name == "floor":
        base = floor_policy(config, bounds)
    elif name in SAC_POLICIES:
        from sbdata.policies.sac import sac_policy

        base = sac_policy(stochastic=name == "sac-stochastic", seed=seed)
    else:
        if water_k is None or air_k is None:
            raise ValueError("policy 'constant' needs water_k and air_k (K)")
        base = constant(bounds, water_k, air_k)
    if noise_sigma is None:
        return base
    return noisy(base, noise_sigma, seed + 1)


def floor_policy(config, bounds: Bounds) -> Policy:
    """The constrained searched floor of `config`'s scenario as an hourly policy for `bounds`."""
    floors = None if config is None else config.searched_floors()
    if floors is None:
        where = "no scenario given" if config is None else f"none searched for {config.resolve().name} as configured"
        raise ValueError(
            f"policy 'floor' needs a searched floor ({where}): run `sbdata floor-search --scenario SCENARIO` with the "
            "same environment options"
        )
    if "dates" in floors:  # a day-sampling scenario: one floor per evaluation date
        table = {d: (f["constrained"]["water_k"], f["constrained"]["air_k"]) for d, f in floors["dates"].items()}
        hint = (
            f": searched on {len(table)} dates; `sbdata floor-search --scenario {config.resolve().name} "
            "--every-training-date` (with the same environment options) searches every training date"
        )
        return dated_hourly_policy(table, bounds, hint)
    found = floors["constrained"]
    return hourly_policy(found["water_k"], found["air_k"], bounds)


__all__ = ["POLICIES", "SAC_POLICIES", "Bounds", "Policy", "make_policy", "mixture", "noisy", "random_uniform"]
