"""d3rlpy trainers at tiny budgets: buffer mixes, the iteration schedule, seeds, resume, discount, reloads."""

from __future__ import annotations

import json

import pytest
import torch

from sbdata.env import SB1Env
from sbdata.train import online
from sbdata.train.buffers import BufferSpecError, parse_mix, select
from sbdata.train.common import TrainingError
from sbdata.train.offline import OfflineTrainConfig, train_offline
from sbdata.train.online import SACTrainConfig, initial_buffer, train_sac

TINY_ENV = {"plan_scale": 0.15, "calibrated": False}


def sac_config(**kw) -> SACTrainConfig:
    base = dict(
        env=TINY_ENV,
        buffer="schedule:300,min-action:200",
        iterations=2,
        updates_per_iteration=3,
        batch_size=32,
        hidden_units=(16, 16),
        eval_every=1,
        checkpoint_every=1,
        converged_last_k=2,
    )
    return SACTrainConfig(**{**base, **kw})


def strip_times(metrics: list[dict]) -> list[dict]:
    return [{k: v for k, v in m.items() if not k.endswith("_s")} for m in metrics]


def metrics(run_dir) -> list[dict]:
    """A run's metric lines without their wall times."""
    return strip_times([json.loads(x) for x in (run_dir / "metrics.jsonl").read_text().splitlines()])


def crash_then_resume(cfg: SACTrainConfig, run_dir, monkeypatch) -> dict:
    """Train with a power cut in the third episode's collection, then rerun the same command; its summary."""
    real = online.collect_episode
    calls = {"n": 0}

    def dies_on_third(*args, **kwargs):
        calls["n"] += 1
        if calls["n"] == 3:
            raise KeyboardInterrupt("power cut")
        return real(*args, **kwargs)

    monkeypatch.setattr(online, "collect_episode", dies_on_third)
    with pytest.raises(KeyboardInterrupt):
        train_sac(cfg, run_dir)
    monkeypatch.setattr(online, "collect_episode", real)
    return train_sac(cfg, run_dir)


def test_paper_defaults():
    cfg = SACTrainConfig()
    assert (cfg.collect_steps, cfg.updates_per_iteration, cfg.batch_size, cfg.buffer_capacity) == (
        288,
        200,
        256,
        50_000,
    )
    assert (cfg.learning_rate, cfg.tau, cfg.hidden_units, cfg.gamma) == (3e-4, 0.005, (256, 256), 0.99)
    assert cfg.effective_gamma == pytest.approx(0.891)
    assert SACTrainConfig(env_discount="ignore").effective_gamma == 0.99


def test_buffer_holds_exactly_the_requested_counts(tiny_datasets):
    env = SB1Env(**TINY_ENV)
    cfg = sac_config(buffer="schedule:300,min-action:200")
    buffer, counts = initial_buffer(cfg, env)
    assert counts == {"sbdata/sb1-summer/schedule-v1": 300, "sbdata/sb1-summer/min-action-v1": 200}
    assert buffer.transition_count == 500
    pieces = select(parse_mix(cfg.buffer, "sb1-summer"), cfg.seed)
    per = {}
    for p in pieces:
        per[p.dataset_id] = per.get(p.dataset_id, 0) + p.transitions
    assert per == counts
    assert [p.transitions for p in pieces] == [288, 12, 200]
    empty, none = initial_buffer(sac_config(buffer="empty"), env)
    assert empty.transition_count == 0 and none == {}


def test_iteration_schedule_seed_and_discount(tiny_datasets, tmp_path):
    summary = train_sac(sac_config(), tmp_path / "a")
    metrics = [json.loads(x) for x in (tmp_path / "a" / "metrics.jsonl").read_text().splitlines()]
    assert metrics[0]["buffer_transitions"] == 500
    assert [m["env_steps"] for m in metrics[1:]] == [288, 576]
    assert [m["grad_steps"] for m in metrics[1:]] == [3, 6]
    # d3rlpy's online writer keeps all 288 transitions of a collected episode here (dummy last action row)
    assert [m["buffer_transitions"] for m in metrics[1:]] == [788, 1076]
    assert summary["effective_gamma"] == pytest.approx(0.891)
    # the machine it ran on: torch's CPU kernels (AVX2, AVX-512) decide which runs are bit-identical
    assert summary["machine"]["torch_cpu_capability"] == torch.backends.cpu.get_cpu_capability()
    assert json.loads((tmp_path / "a" / "summary.json").read_text())["machine"] == summary["machine"]
    import d3rlpy

    model = d3rlpy.load_learnable(str(tmp_path / "a" / "final.d3"), device="cpu")
    assert model.config.gamma == pytest.approx(0.891)
    from sbdata.env import make_config
    from sbdata.train.common import evaluate_actor

    reloaded = evaluate_actor(make_config(**TINY_ENV), model.predict, 17321)
    assert reloaded["episode_return"] == summary["last"]["episode_return"], (
        "the reloaded policy acts as the trained one"
    )
    assert summary["converged"]["last_k"] == 2
    e = summary["last"]
    assert e["total_cost_usd"] == pytest.approx(e["electricity_cost_usd"] + e["gas_cost_usd"])
    assert e["gap_to_floor_usd"] == pytest.approx(e["total_cost_usd"] - summary["floor_usd"])
    again = train_sac(sac_config(), tmp_path / "b")
    assert strip_times([json.loads(x) for x in (tmp_path / "b" / "metrics.jsonl").read_text().splitlines()]) == (
        strip_times(metrics)
    )
    assert again["converged"] == summary["converged"]
    other = train_sac(sac_config(seed=1), tmp_path / "c")
    assert other["last"]["episode_return"] != summary["last"]["episode_return"] or other != summary
    ignore = train_sac(sac_config(env_discount="ignore", iterations=1), tmp_path / "d")
    assert ignore["effective_gamma"] == 0.99


def test_resume_equals_an_uninterrupted_run(tiny_datasets, tmp_path, monkeypatch):
    cfg = sac_config(iterations=3)
    full = train_sac(cfg, tmp_path / "full")
    resumed = crash_then_resume(cfg, tmp_path / "resumed", monkeypatch)
    assert metrics(tmp_path / "resumed") == metrics(tmp_path / "full")
    assert resumed["converged"] == full["converged"]


def test_run_directory_of_another_config_is_refused(tiny_datasets, tmp_path):
    train_sac(sac_config(iterations=1), tmp_path / "r")
    with pytest.raises(TrainingError, match="another config .*buffer"):
        train_sac(sac_config(iterations=1, buffer="schedule:100"), tmp_path / "r")
    # The same trainer config in a scenario that changed since (here: its reward cap) is another run too.
    saved = tmp_path / "r" / "config.json"
    config = json.loads(saved.read_text())
    saved.write_text(json.dumps({**config, "environment": "0" * 12}))
    with pytest.raises(TrainingError, match=r"another config \(differs in \['environment'\]\)"):
        train_sac(sac_config(iterations=1), tmp_path / "r")
    # A directory from before runs recorded their environment is checked by its stored references...
    legacy = {k: v for k, v in config.items() if k != "environment"}
    reference = tmp_path / "r" / "reference.json"
    good = json.loads(reference.read_text())
    reference.write_text(json.dumps({**good, "floor": {**good["floor"], "episode_return": -1.0}}))
    saved.write_text(json.dumps(legacy))
    with pytest.raises(TrainingError, match="was made in another environment than this one: its floor returned -1"):
        train_sac(sac_config(iterations=1), tmp_path / "r")
    assert "environment" not in json.loads(saved.read_text()), "a refused directory is left as it was"
    # ...and gains it when they are what this env measures.
    reference.write_text(json.dumps(good))
    train_sac(sac_config(iterations=1), tmp_path / "r")
    assert json.loads(saved.read_text())["environment"] == config["environment"]


@pytest.mark.parametrize(
    ("buffer", "error", "message"),
    [
        ("warp:100", BufferSpecError, "no dataset 'warp'"),
        ("schedule:900", BufferSpecError, "holds 864 transitions; 900 were asked for"),
        ("schedule:600,min-action:600", BufferSpecError, "buffer holds 1,000"),
        ("schedule=100", BufferSpecError, "malformed mix item"),
    ],
)
def test_bad_buffer_specs_fail_before_training(tiny_datasets, tmp_path, buffer, error, message):
    with pytest.raises(error, match=message):
        train_sac(sac_config(buffer=buffer, buffer_capacity=1000), tmp_path / "x")
    assert not (tmp_path / "x" / "metrics.jsonl").exists()


def test_bad_hyperparameters_are_named():
    with pytest.raises(TrainingError, match="env_discount"):
        SACTrainConfig(env_discount="maybe")
    with pytest.raises(TrainingError, match="iterations must be"):
        SACTrainConfig(iterations=0)
    with pytest.raises(TrainingError, match="unknown offline algorithm 'ppo'"):
        OfflineTrainConfig(algorithm="ppo")
    with pytest.raises(TypeError):
        SACTrainConfig(learning_rat=1e-3)


@pytest.mark.parametrize("algorithm", ["cql", "iql", "td3bc", "bc"])
def test_offline_algorithms_train_evaluate_and_reload(tiny_datasets, tmp_path, algorithm):
    import d3rlpy

    cfg = OfflineTrainConfig(
        algorithm=algorithm,
        env=TINY_ENV,
        dataset="schedule:0.5,min-action:0.5",
        total_transitions=600,
        updates=4,
        eval_every=2,
        batch_size=32,
        hidden_units=(16, 16),
    )
    summary = train_offline(cfg, tmp_path / algorithm)
    assert summary["dataset"] == {"sbdata/sb1-summer/schedule-v1": 300, "sbdata/sb1-summer/min-action-v1": 300}
    assert summary["converged"]["last_k"] == 2
    assert summary["machine"]["torch"] == torch.__version__
    model = d3rlpy.load_learnable(str(tmp_path / algorithm / "final.d3"), device="cpu")
    # the reloaded model acts exactly as the trained one did in its last evaluation
    from sbdata.env import make_config
    from sbdata.train.common import evaluate_actor

    day = evaluate_actor(make_config(**TINY_ENV), model.predict, 17321)
    assert day["total_cost_usd"] == summary["last"]["total_cost_usd"]
    assert day["episode_return"] == summary["last"]["episode_return"]
    again = train_offline(cfg, tmp_path / f"{algorithm}-again")
    assert again["last"] == summary["last"]


def test_corrupt_checkpoint_is_reported_before_training(tiny_datasets, tmp_path):
    cfg = sac_config(iterations=1)
    train_sac(cfg, tmp_path / "r")
    (tmp_path / "r" / "checkpoint" / "state.pkl").write_bytes(b"not a pickle")
    before = (tmp_path / "r" / "metrics.jsonl").read_text()
    with pytest.raises(TrainingError, match="cannot be resumed"):
        train_sac(cfg, tmp_path / "r")
    assert (tmp_path / "r" / "metrics.jsonl").read_text() == before


def test_fourier_observations_take_a_prefilled_buffer(tiny_datasets, tmp_path):
    """Datasets hold sbsim's 53 features; a 61-feature run gets them converted exactly from the clock."""
    from sbdata.env import make_config

    cfg = sac_config(env={**TINY_ENV, "observation": "fourier"}, iterations=1)
    env = SB1Env(**cfg.env)
    buffer, _ = initial_buffer(cfg, env)
    assert buffer.episodes[0].observations.shape[1] == 61
    summary = train_sac(cfg, tmp_path / "f")
    assert summary["last"]["total_cost_usd"] > 0
    assert make_config(**cfg.env).observation == "fourier"


def _buffer_episodes(run_dir) -> tuple[list, int | None]:
    import pickle

    with (run_dir / "checkpoint" / "state.pkl").open("rb") as f:
        state = pickle.load(f)
    return state["episodes"], state["demo_episodes"]


def test_kept_demonstrations_are_never_evicted_and_resume_exactly(tiny_datasets, tmp_path, monkeypatch):
    import numpy as np

    kept = sac_config(buffer="schedule:300", buffer_capacity=700, keep_demonstrations=True, iterations=4)
    train_sac(kept, tmp_path / "kept")
    episodes, demo_episodes = _buffer_episodes(tmp_path / "kept")
    demos = select(parse_mix("schedule:300", "sb1-summer"), kept.seed)
    assert demo_episodes == len(demos) == 2
    for (obs, *_), piece in zip(episodes[:demo_episodes], demos, strict=True):
        np.testing.assert_array_equal(obs[: len(piece.observations)], piece.observations)
    online_count = sum(len(e[1]) - 1 for e in episodes[demo_episodes:])
    assert online_count <= 700 - 300 + 288  # d3rlpy's FIFO drops whole episodes once over its 400
    train_sac(sac_config(buffer="schedule:300", buffer_capacity=700, iterations=4), tmp_path / "fifo")
    fifo, none = _buffer_episodes(tmp_path / "fifo")
    assert none is None and not any(np.array_equal(e[0][:10], demos[0].observations[:10]) for e in fifo)
    # a crash and a resume end where the uninterrupted run ended
    crash_then_resume(kept, tmp_path / "resumed", monkeypatch)
    assert metrics(tmp_path / "resumed") == metrics(tmp_path / "kept")


def test_a_fixed_temperature_stays_fixed(tiny_datasets, tmp_path):
    train_sac(sac_config(fixed_temperature=0.05, iterations=2), tmp_path / "t")
    temps = [json.loads(x)["temp"] for x in (tmp_path / "t" / "metrics.jsonl").read_text().splitlines()[1:]]
    assert temps == pytest.approx([0.05, 0.05])
    with pytest.raises(TrainingError, match="fixed_temperature must be a number > 0"):
        sac_config(fixed_temperature=0.0)
    with pytest.raises(TrainingError, match="needs room for online ones"):
        initial_buffer(
            sac_config(buffer="schedule:500", buffer_capacity=500, keep_demonstrations=True), SB1Env(**TINY_ENV)
        )
