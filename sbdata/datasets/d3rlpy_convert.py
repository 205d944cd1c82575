"""Lossless conversion of episodes to d3rlpy (its own `get_minari` misaligns Minari 0.5 episodes).

A d3rlpy `Episode` holds T observations for T actions and drops the last transition of a timed-out
episode, since it has no next observation. Here every episode keeps all of its transitions: the
final observation is appended with one dummy action and reward row (zeros), which d3rlpy only uses as
`next_action` of the last step, and which the Q-learning algorithms here never read.
"""

from __future__ import annotations

import numpy as np

from sbdata.datasets.generate import Episodes


def to_d3rlpy_episodes(episodes: Episodes) -> list:
    """One d3rlpy `Episode` per episode, float32, with every transition kept."""
    from sbdata.d3rlpy_support import import_d3rlpy

    import_d3rlpy()
    from d3rlpy.dataset import Episode

    out = []
    for i in range(episodes.n_episodes):
        obs = episodes.observations[i].astype(np.float32)
        act = episodes.actions[i].astype(np.float32)
        rew = episodes.rewards[i].astype(np.float32)[:, None]
        if episodes.terminations[i, -1]:
            out.append(Episode(obs[:-1], act, rew, terminated=True))
        else:
            out.append(
                Episode(
                    obs,
                    np.vstack([act, np.zeros_like(act[:1])]),
                    np.vstack([rew, np.zeros_like(rew[:1])]),
                    terminated=False,
                )
            )
    return out


def to_replay_buffer(episodes: Episodes):
    """A d3rlpy `ReplayBuffer` (infinite, continuous, 2 actions) holding `episodes`."""
    from sbdata.d3rlpy_support import replay_buffer

    return replay_buffer(to_d3rlpy_episodes(episodes))
