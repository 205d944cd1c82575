"""Seeded stochastic policies: uniform random actions, Gaussian noise around a policy, per-step mixtures."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from sbdata.policies.rules import Policy


def random_uniform(seed: int) -> Policy:
    """Actions uniform in [-1, 1]^2, from `numpy.random.default_rng(seed)`."""
    rng = np.random.default_rng(seed)

    def policy(obs: np.ndarray, t_utc: np.ndarray) -> np.ndarray:
        return rng.uniform(-1.0, 1.0, (len(obs), 2))

    return policy


def noisy(base: Policy, sigma: float, seed: int) -> Policy:
    """`base` plus N(0, sigma^2) noise on each action dimension, clipped to [-1, 1]."""
    if not (np.isfinite(sigma) and sigma >= 0):
        raise ValueError(f"noise sigma must be a finite value >= 0, got {sigma}")
    rng = np.random.default_rng(seed)

    def policy(obs: np.ndarray, t_utc: np.ndarray) -> np.ndarray:
        a = base(obs, t_utc)
        return np.clip(a + rng.normal(0.0, sigma, a.shape), -1.0, 1.0)

    return policy


def mixture(components: Sequence[Policy], weights: Sequence[float], seed: int) -> Policy:
    """At every step each building follows one component, drawn with probabilities `weights`."""
    w = np.asarray(weights, np.float64)
    if len(components) != len(w) or len(w) == 0 or (w < 0).any() or not np.isfinite(w).all() or w.sum() <= 0:
        raise ValueError(f"mixture needs one weight >= 0 per component with a positive sum, got {list(weights)}")
    p = w / w.sum()
    rng = np.random.default_rng(seed)

    def policy(obs: np.ndarray, t_utc: np.ndarray) -> np.ndarray:
        pick = rng.choice(len(components), size=len(obs), p=p)
        actions = np.stack([c(obs, t_utc) for c in components])  # every component steps, so each stays in sync
        return actions[pick, np.arange(len(obs))]

    return policy
