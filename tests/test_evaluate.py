"""`sbdata evaluate`: every kind of agent, the record it writes, the errors it names, and the leaderboard merge."""

from __future__ import annotations

import json
from pathlib import Path

import jsonschema
import numpy as np
import pytest

from sbdata.cli import main
from sbdata.study.report import report

from .conftest import TINY

EVAL = Path(__file__).resolve().parents[1] / "eval"
TINY_ARGS = ["--plan-scale", "0.15", "--uncalibrated", "--held-out", "2"]
AGENTS = """import numpy as np

def zeros(obs):
    return np.zeros(2)

def nan(obs):
    return np.array([np.nan, 0.0])

def three(obs):
    return np.zeros(3)

def broken(obs):
    raise RuntimeError("no model loaded")
"""


def evaluate(capsys, policy: str, out: Path, *extra: str) -> dict:
    assert main(["evaluate", policy, *TINY_ARGS, "--out", str(out), *extra]) == 0
    printed = capsys.readouterr().out
    assert "evaluation day (occupancy seed 17321)" in printed and "held-out days (2 occupancy seeds" in printed
    assert "measured on sb1-summer" in printed and "uncalibrated" in printed
    record = json.loads(out.read_text())
    jsonschema.validate(record, json.loads((EVAL / "record.schema.json").read_text()))
    return record


def test_rule_policy_record_and_its_references(tiny_env, tmp_path, capsys):
    record = evaluate(capsys, "min-action", tmp_path / "min.json")
    s = record["summary"]
    assert record["kind"] == "evaluation" and record["policy"]["kind"] == "rule"
    assert s["evaluation_day"]["total_cost_usd"] == pytest.approx(s["floor_usd"])  # min-action is the floor
    day, floor, random = s["evaluation_day"], s["floor_usd"], s["random_usd"]
    if random > floor:
        assert day["normalised_score"] == pytest.approx(100.0)
    else:  # the tiny uncalibrated building: random actions beat min-action, so no score is defined
        assert day["normalised_score"] is None
    assert s["held_out"]["seeds"] == [50_000, 50_001]
    assert all(d["gap_to_floor_usd"] == pytest.approx(0.0) for d in s["held_out"]["days"])


@pytest.fixture(scope="module")
def d3_file(tiny_datasets, tmp_path_factory):
    from sbdata.train.offline import OfflineTrainConfig, train_offline

    run = tmp_path_factory.mktemp("bc")
    cfg = OfflineTrainConfig(
        algorithm="bc", env=TINY, dataset="schedule:300", updates=2, eval_every=2, batch_size=32, hidden_units=(8,)
    )
    train_offline(cfg, run)
    return run / "final.d3"


def test_d3rlpy_file_and_policy_folder(d3_file, tmp_path, capsys):
    from sbdata.policies.sac import sha256_file

    record = evaluate(capsys, str(d3_file), tmp_path / "d3.json")
    assert record["policy"]["kind"] == "d3rlpy" and record["policy"]["sha256"] == sha256_file(d3_file)
    folder = tmp_path / "my-policy"
    folder.mkdir()
    (folder / "model.d3").write_bytes(d3_file.read_bytes())
    (folder / "card.json").write_text(json.dumps({"checkpoint": "model.d3", "sha256": sha256_file(d3_file)}))
    from_folder = evaluate(capsys, str(folder), tmp_path / "dir.json")
    assert from_folder["policy"]["kind"] == "policy-dir"
    assert from_folder["summary"]["evaluation_day"] == record["summary"]["evaluation_day"]
    (folder / "card.json").write_text(json.dumps({"checkpoint": "model.d3", "sha256": "0" * 64}))
    with pytest.raises(SystemExit) as e:
        main(["evaluate", str(folder), *TINY_ARGS, "--out", str(tmp_path / "bad.json")])
    assert e.value.code == 2 and "sha256" in capsys.readouterr().err
    assert not (tmp_path / "bad.json").exists()


def test_sb3_zip(tiny_env, tmp_path, capsys):
    from stable_baselines3 import PPO

    from sbdata.integrations.sb3 import SB3VecEnv

    model = PPO("MlpPolicy", SB3VecEnv(num_envs=2, **TINY), n_steps=16, batch_size=32, policy_kwargs={"net_arch": [8]})
    model.learn(32)
    model.save(tmp_path / "ppo.zip")
    record = evaluate(capsys, str(tmp_path / "ppo.zip"), tmp_path / "ppo.json", "--name", "my-ppo")
    assert record["policy"]["kind"] == "sb3" and record["run"]["method"] == "my-ppo"


def test_callable_in_a_file(tiny_env, tmp_path, capsys):
    (tmp_path / "agents.py").write_text(AGENTS)
    record = evaluate(capsys, f"{tmp_path / 'agents.py'}:zeros", tmp_path / "zeros.json")
    assert record["policy"]["kind"] == "callable" and record["run"]["method"] == "zeros"


@pytest.mark.parametrize(
    ("policy", "message"),
    [
        ("agents.py:nan", "non-finite actions at step 0"),
        ("agents.py:three", r"shape \(3,\); expected \(2,\)"),
        ("agents.py:broken", "raised RuntimeError.*no model loaded"),
        ("agents.py:missing", "has no callable 'missing'"),
        ("notes.txt", "not a policy file sbdata can load"),
        ("garbage.d3", "is not a d3rlpy policy file"),
        ("garbage.zip", "not a stable-baselines3 file"),
        ("no-such-agent", "no agent 'no-such-agent'"),
    ],
)
def test_bad_agents_are_named_and_write_nothing(tiny_env, tmp_path, capsys, monkeypatch, policy, message):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "agents.py").write_text(AGENTS)
    (tmp_path / "notes.txt").write_text("not a policy")
    (tmp_path / "garbage.d3").write_bytes(b"\x80\x04garbage")
    (tmp_path / "garbage.zip").write_bytes(b"PK not really")
    with pytest.raises(SystemExit) as e:
        main(["evaluate", policy, *TINY_ARGS])
    assert e.value.code == 2
    err = capsys.readouterr().err
    assert err.startswith("sbdata: error: ") and __import__("re").search(message, err), err
    assert not (tmp_path / "runs").exists()


def test_a_constant_policy_takes_its_setpoints_and_each_pair_is_its_own_agent(tiny_env, tmp_path, capsys):
    warm = evaluate(capsys, "constant", tmp_path / "warm.json", "--water", "330", "--air", "295")
    cool = evaluate(capsys, "constant", tmp_path / "cool.json", "--water", "330", "--air", "287.5")
    assert warm["policy"]["spec"] == "constant --water 330.0 --air 295.0"
    assert warm["run"]["method"] == "constant-330.0-295.0"
    assert warm["run"]["run_id"] != cool["run"]["run_id"]
    assert warm["summary"]["evaluation_day"]["total_cost_usd"] != cool["summary"]["evaluation_day"]["total_cost_usd"]
    for policy, extra, message in [
        ("constant", [], "needs both of its setpoints: --water K --air K"),
        ("constant", ["--air", "290"], "needs both of its setpoints"),
        ("constant", ["--water", "400", "--air", "290"], r"\(400.0, 290.0\) K are outside the action bounds"),
        ("schedule", ["--air", "290"], "setpoints of the 'constant' policy only, not of 'schedule'"),
    ]:
        with pytest.raises(SystemExit):
            main(["evaluate", policy, *TINY_ARGS, "--out", str(tmp_path / "bad.json"), *extra])
        err = capsys.readouterr().err
        assert err.startswith("sbdata: error: ") and __import__("re").search(message, err), err
    assert not (tmp_path / "bad.json").exists()


def test_observation_shape_mismatch_is_named(tiny_datasets, tmp_path, capsys):
    from sbdata.train.offline import OfflineTrainConfig, train_offline

    cfg = OfflineTrainConfig(
        algorithm="bc",
        env={**TINY, "observation": "fourier"},
        dataset="schedule:300",
        updates=2,
        eval_every=2,
        batch_size=32,
        hidden_units=(8,),
    )
    train_offline(cfg, tmp_path / "fourier")
    with pytest.raises(SystemExit):
        main(["evaluate", str(tmp_path / "fourier" / "final.d3"), *TINY_ARGS, "--out", str(tmp_path / "r.json")])
    err = capsys.readouterr().err
    assert "shape (61,)" in err and "--observation fourier" in err and "(53,)" in err
    assert main(["evaluate", str(tmp_path / "fourier" / "final.d3"), *TINY_ARGS, "--observation", "fourier",
                 "--out", str(tmp_path / "r.json")]) == 0  # fmt: skip


def test_evaluated_agents_join_a_leaderboard(tiny_env, tmp_path, capsys):
    record_path = tmp_path / "schedule.json"
    evaluate(capsys, "schedule", record_path)
    results = tmp_path / "study"
    (results / "records").mkdir(parents=True)
    (results / "study.json").write_text(json.dumps({"name": "mine", "spec_sha256": "a" * 64}))
    report(results, tmp_path / "board", extra_records=[record_path])
    board = json.loads((tmp_path / "board" / "leaderboard.json").read_text())
    jsonschema.validate(board, json.loads((EVAL / "leaderboard.schema.json").read_text()))
    agents = [e for e in board["entries"] if e.get("kind") == "evaluation"]
    assert len(agents) == 1 and agents[0]["held_out_total_cost_usd"]["n"] == 2
    assert {e["method"] for e in board["entries"] if e["algorithm"] == "rule" and "deterministic_cost_usd" in e} == {
        "schedule",
        "floor (min-action)",
        "random",
    }
    md = (tmp_path / "board" / "leaderboard.md").read_text()
    assert "| evaluated |" in md
    np.testing.assert_allclose(
        agents[0]["total_cost_usd"]["mean"], json.loads(record_path.read_text())["summary"]["schedule_usd"]
    )


def test_added_records_are_keyed_by_run_and_say_what_they_were_measured_on(tiny_env, tmp_path, capsys):
    evaluate(capsys, "schedule", tmp_path / "a.json", "--name", "mine")
    evaluate(capsys, "min-action", tmp_path / "b.json", "--name", "mine")  # another agent under the same name
    results = tmp_path / "study"
    (results / "records").mkdir(parents=True)
    (results / "study.json").write_text(json.dumps({"name": "mine", "spec_sha256": "a" * 64}))
    report(results, tmp_path / "board", extra_records=[tmp_path / "a.json", tmp_path / "b.json"])
    board = json.loads((tmp_path / "board" / "leaderboard.json").read_text())
    agents = [e for e in board["entries"] if e.get("kind") == "evaluation"]
    assert len(agents) == 2 and all(e["seeds"] == [0] for e in agents)
    assert {e["measured_on"] for e in board["entries"]} == {
        "zone fidelity, uncalibrated, uniform 294 K, plan scale 0.15"
    }
    with pytest.raises(ValueError, match="already holds"):
        report(results, tmp_path / "again", extra_records=[tmp_path / "a.json", tmp_path / "a.json"])
    (tmp_path / "bad.json").write_text("{}")
    with pytest.raises(ValueError, match="cannot be added"):
        report(results, tmp_path / "again", extra_records=[tmp_path / "bad.json"])
