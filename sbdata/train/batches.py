"""Replay minibatches gathered from arrays: the same draws and the same arrays as d3rlpy's own sampling.

d3rlpy's `ReplayBuffer.sample_transition_batch` builds one Python `Transition` per row (a scalar draw from
numpy's global RNG, the transition picker, then stacking): about 8 ms of a 44 ms SAC update on one core
here (`bench/train_speed.py`). `ArrayReplay` keeps a d3rlpy buffer and, beside it, every transition its
picker gives, in arrays in the buffer's own order (a ring for a FIFO buffer). A batch is one vector draw
`np.random.randint(count, size=batch)`, which takes the same values from the legacy global RNG as
`batch` scalar draws, and one gather: the same rows, the same float32 bits, the RNG left in the same
state (`tests/test_batches.py` checks all three against d3rlpy).
"""

from __future__ import annotations

import numpy as np

from sbdata.d3rlpy_support import replay_buffer

FIELDS = ("observations", "actions", "rewards", "next_observations", "next_actions", "terminals")


class ArrayReplay:
    """A d3rlpy `ReplayBuffer` of `episodes` (FIFO of `capacity` transitions, or infinite with None; an empty
    one needs `env` for its signatures), sampled from arrays.

    Append episodes through `append_episode` only, so that the arrays follow the buffer; `replay` is the
    d3rlpy buffer itself (what d3rlpy's builders read; its `episodes` are what checkpoints keep).
    """

    def __init__(self, episodes: list, capacity: int | None = None, env=None) -> None:
        self.replay = replay_buffer(episodes, capacity, env=env)
        self.capacity = capacity
        self._data: dict[str, np.ndarray] = {}
        self._head = 0  # ring position of the oldest transition
        self._count = 0
        buffered = self.replay.buffer
        self._add([buffered[i] for i in range(self.replay.transition_count)])

    @property
    def transition_count(self) -> int:
        return self._count

    @property
    def episodes(self) -> list:
        return list(self.replay.episodes)

    def append_episode(self, episode) -> None:
        self.replay.append_episode(episode)
        self._add([(episode, i) for i in range(episode.transition_count)])

    def _add(self, items: list) -> None:
        """Store the picker's transitions of (episode, index) `items`, the oldest evicted past `capacity`."""
        if not items:
            return
        picked = [self.replay.transition_picker(episode, index) for episode, index in items]
        rows = {
            "observations": np.stack([t.observation for t in picked]),
            "actions": np.stack([t.action for t in picked]),
            "rewards": np.stack([t.reward for t in picked]),
            "next_observations": np.stack([t.next_observation for t in picked]),
            "next_actions": np.stack([t.next_action for t in picked]),
            "terminals": np.array([t.terminal for t in picked]).reshape(-1, 1),
        }
        if self.capacity is not None and len(picked) > self.capacity:
            rows = {k: v[-self.capacity :] for k, v in rows.items()}
        n = len(rows["actions"])
        if not self._data:
            size = self.capacity if self.capacity is not None else n
            self._data = {k: np.zeros((size, *v.shape[1:]), np.float32) for k, v in rows.items()}
        size = len(self._data["actions"])
        if self.capacity is None and self._count + n > size:  # infinite: grow, keeping the order
            grown = max(2 * size, self._count + n)
            pad = {k: np.zeros((grown - size, *v.shape[1:]), np.float32) for k, v in self._data.items()}
            self._data = {k: np.concatenate([v, pad[k]]) for k, v in self._data.items()}
            size = grown
        positions = (self._head + self._count + np.arange(n)) % size
        for k, v in rows.items():
            self._data[k][positions] = v
        overflow = max(self._count + n - size, 0)
        self._head = (self._head + overflow) % size
        self._count += n - overflow

    def gather(self, indices: np.ndarray):
        """The d3rlpy `TransitionMiniBatch` of the transitions at buffer positions `indices` (oldest = 0)."""
        from d3rlpy.dataset import TransitionMiniBatch

        positions = (self._head + indices) % len(self._data["actions"])
        rows = {k: self._data[k][positions] for k in FIELDS}
        return TransitionMiniBatch(**rows, intervals=np.ones((len(indices), 1), np.float32), transitions=[])

    def draw(self, batch_size: int) -> np.ndarray:
        """`batch_size` positions, drawn as d3rlpy's `sample_transition` draws them, from numpy's global RNG."""
        if batch_size == 0:  # no draw, as d3rlpy makes none for no transitions
            return np.zeros(0, np.int64)
        return np.random.randint(self._count, size=batch_size)  # noqa: NPY002 - d3rlpy's own RNG

    def sample_transition_batch(self, batch_size: int):
        """What `self.replay.sample_transition_batch(batch_size)` returns, in array passes."""
        return self.gather(self.draw(batch_size))


def concat_batches(batches: list):
    """One `TransitionMiniBatch` of `batches`' rows, in order."""
    from d3rlpy.dataset import TransitionMiniBatch

    fields = (*FIELDS, "intervals")
    return TransitionMiniBatch(**{k: np.concatenate([getattr(b, k) for b in batches]) for k in fields}, transitions=[])
