"""Array-gathered replay batches equal d3rlpy's own: same rows, same bits, same global RNG state after."""

from __future__ import annotations

import numpy as np
import pytest

from sbdata.train.batches import FIELDS as ARRAY_FIELDS
from sbdata.train.batches import ArrayReplay
from sbdata.train.online import KeptDemonstrations

FIELDS = (*ARRAY_FIELDS, "intervals")


def episode(rng: np.random.Generator, steps: int, terminated: bool):
    from d3rlpy.dataset import Episode

    rows = steps if terminated else steps + 1
    return Episode(
        rng.standard_normal((rows, 5)).astype(np.float32),
        rng.uniform(-1, 1, (rows, 2)).astype(np.float32),
        rng.standard_normal((rows, 1)).astype(np.float32),
        terminated=terminated,
    )


def same_draws(ours, theirs, batch_size: int, seed: int) -> None:
    """`ours` and `theirs` (callables of a batch size) give equal batches and leave the RNG equal."""
    np.random.seed(seed)  # noqa: NPY002 - d3rlpy samples from the global RNG
    a = ours(batch_size)
    after_ours = np.random.get_state()[1].copy()  # noqa: NPY002
    np.random.seed(seed)  # noqa: NPY002
    b = theirs(batch_size)
    assert np.array_equal(after_ours, np.random.get_state()[1])  # noqa: NPY002
    for k in FIELDS:
        x, y = getattr(a, k), getattr(b, k)
        assert x.dtype == y.dtype == np.float32 and x.shape == y.shape, k
        assert np.array_equal(x.view(np.uint32), y.view(np.uint32)), k


@pytest.mark.parametrize("capacity", [None, 700])
def test_batches_equal_d3rlpys_through_fifo_eviction(capacity):
    rng = np.random.default_rng(0)
    ours = ArrayReplay([episode(rng, 150, False)], capacity)
    replay = ours.replay
    for i in range(8):  # 150 + 8 x ~130 transitions: a 700 FIFO evicts partial episodes
        ours.append_episode(episode(rng, int(rng.integers(60, 200)), terminated=i % 3 == 0))
        assert ours.transition_count == replay.transition_count
        same_draws(ours.sample_transition_batch, replay.sample_transition_batch, 64, seed=i)
    assert capacity is None or replay.transition_count == capacity


def test_an_episode_longer_than_the_buffer_keeps_its_last_transitions():
    rng = np.random.default_rng(1)
    ours = ArrayReplay([episode(rng, 10, False)], 100)
    replay = ours.replay
    ours.append_episode(episode(rng, 250, True))
    assert ours.transition_count == replay.transition_count == 100
    same_draws(ours.sample_transition_batch, replay.sample_transition_batch, 300, seed=5)


def test_kept_demonstrations_draw_as_the_transition_by_transition_sampler():
    """The binomial split, then the demonstrations' draws, then the online ones: as one draw per row."""
    from d3rlpy.dataset import TransitionMiniBatch

    rng = np.random.default_rng(2)
    demonstrations = ArrayReplay([episode(rng, 288, False) for _ in range(3)])
    kept = KeptDemonstrations(demonstrations, ArrayReplay([episode(rng, 20, False)], 500))
    demos, online = kept.demonstrations.replay, kept.online.replay
    for _ in range(4):
        kept.append_episode(episode(rng, 288, False))

    def row_by_row(batch_size: int):
        share = demos.transition_count / (demos.transition_count + online.transition_count)
        k = int(np.random.binomial(batch_size, share))  # noqa: NPY002
        picks = [demos.sample_transition() for _ in range(k)]
        picks += [online.sample_transition() for _ in range(batch_size - k)]
        return TransitionMiniBatch.from_transitions(picks)

    for seed in range(5):
        same_draws(kept.sample_transition_batch, row_by_row, 256, seed)


def test_sac_training_is_unchanged_by_array_batches(tiny_datasets, tmp_path, monkeypatch):
    """The same run with d3rlpy's own sampling gives the same metrics, bit for bit."""
    from sbdata.train.online import train_sac
    from tests.test_train import metrics, sac_config

    cfg = sac_config(buffer="schedule:300,min-action:200", iterations=3, updates_per_iteration=5, eval_every=1)
    train_sac(cfg, tmp_path / "arrays")
    monkeypatch.setattr(ArrayReplay, "sample_transition_batch", lambda self, n: self.replay.sample_transition_batch(n))
    train_sac(cfg, tmp_path / "d3rlpy")
    assert metrics(tmp_path / "arrays") == metrics(tmp_path / "d3rlpy")
