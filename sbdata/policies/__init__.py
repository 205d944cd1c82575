"""Behaviour policies: batched maps from observations (and the env clock) to actions in [-1, 1].

Every policy has a stable name (`POLICIES`) and is built by `make_policy(name, bounds, **options)`.
A policy is called as `policy(obs (B, F), t_utc (B,))` and returns actions (B, 2) in [-1, 1]: index 0
the supply-water setpoint, index 1 the AHU supply-air heating setpoint, mapped onto `bounds`.
"""

from sbdata.policies.base import POLICIES, Bounds, Policy, make_policy

__all__ = ["POLICIES", "Bounds", "Policy", "make_policy"]
