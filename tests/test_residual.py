"""The residual diagnostic (`sbdata study residual`): its figures on hand-computed cases, stub policies, a SAC whose
output is pinned, the shipped policy, and the bounds as a study axis (eval/residual.toml)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from sbdata.cli import main
from sbdata.study import residual
from sbdata.study.spec import StudySpecError, read_spec

ROOT = Path(__file__).resolve().parents[1]
BOUNDS = ((310.0, 355.0), (285.0, 300.0))


def test_native_setpoints_and_kelvin_per_unit():
    native = residual.to_native(np.array([[-1.0, -1.0], [0.0, 0.0], [1.0, 1.0]]), *BOUNDS)
    assert native.tolist() == [[310.0, 285.0], [332.5, 292.5], [355.0, 300.0]]
    assert residual.half_ranges_k(*BOUNDS).tolist() == [22.5, 7.5]


def test_saturation_is_counted_per_dimension_and_against_the_floors_bound():
    a = np.array([[0.995, -0.2], [0.98, -0.999], [-0.99, 0.5], [1.0, -1.0]])
    floor = np.tile([1.0, -1.0], (4, 1))
    s = residual.saturation(a, floor)
    assert s["at_bound"] == [0.75, 0.5]  # water: 0.995, -0.99, 1.0; air: -0.999, -1.0
    assert s["at_high"] == [0.5, 0.0] and s["at_low"] == [0.25, 0.5]
    assert s["floor_at_bound"] == [1.0, 1.0]
    assert s["at_floor_bound"] == [0.5, 0.5]  # -0.99 is at a bound, but not the floor's
    interior = residual.saturation(a, np.zeros((4, 2)))
    assert interior["floor_at_bound"] == [0.0, 0.0] and interior["at_floor_bound"] == [None, None]
    samples = np.array([[[1.0, 0.0], [0.5, -1.0]], [[0.999, 0.99], [-0.2, 0.0]]])  # (2 steps, 2 samples, 2)
    s = residual.saturation(samples, np.array([[1.0, -1.0], [1.0, 1.0]]))
    assert s["at_bound"] == [0.5, 0.5]
    assert s["at_floor_bound"] == [0.5, 0.5]  # air: -1.0 at step 0 (floor -1), 0.99 at step 1 (floor +1)


def test_distance_in_action_units_and_kelvin_with_hourly_means():
    a = np.array([[0.5, 0.0], [1.0, -1.0]])
    floor = np.array([[1.0, -1.0], [1.0, -1.0]])
    d = residual.distance(a, floor, *BOUNDS, hours=np.array([3, 3]))
    assert d["action"]["mean"] == [-0.25, 0.5] and d["action"]["max_abs"] == [0.5, 1.0]
    assert d["action"]["rms"] == pytest.approx([np.sqrt(0.125), np.sqrt(0.5)])
    assert d["k"]["mean"] == pytest.approx([-5.625, 3.75]) and d["k"]["max_abs"] == pytest.approx([11.25, 7.5])
    assert d["hourly_k"][3] == pytest.approx([-5.625, 3.75])
    assert d["hourly_k"][0] is None and len(d["hourly_k"]) == 24


def test_the_swap_decomposition_adds_up_to_the_gap():
    costs = {"policy": 10.0, "floor": 7.0, "policy_water_floor_air": 9.0, "floor_water_policy_air": 7.5}
    s = residual.swap_decomposition(costs)
    assert (s["gap_usd"], s["water_usd"], s["air_usd"], s["interaction_usd"]) == (3.0, 2.0, 0.5, 0.5)
    assert s["water_usd"] + s["air_usd"] + s["interaction_usd"] == s["gap_usd"]
    assert s["water_given_policy_air_usd"] == 2.5 and s["air_given_policy_water_usd"] == 1.0
    assert s["water_given_policy_air_usd"] + s["air_usd"] == s["gap_usd"] == s["air_given_policy_water_usd"] + 2.0
    assert s["water_given_policy_air_usd"] == s["water_usd"] + s["interaction_usd"]
    assert s["water_share_of_gap"] == pytest.approx(2 / 3)
    with pytest.raises(ValueError, match="missing"):
        residual.swap_decomposition({"policy": 1.0, "floor": 1.0})


def test_summary_and_table_of_a_hand_made_day():
    a = np.array([[0.995, -0.2], [0.98, -0.999]])
    floor = np.tile([1.0, -1.0], (2, 1))
    costs = {"policy": 10.0, "floor": 7.0, "policy_water_floor_air": 9.0, "floor_water_policy_air": 7.5}
    s = residual.summarise(a, floor, None, np.array([0, 1]), *BOUNDS, costs)
    assert s["steps"] == 2 and s["sampled_saturation"] is None
    assert s["setpoints_k"]["max"][0] == pytest.approx(355.0 - 0.005 * 22.5)
    table = residual.markdown({"model": "m", "scenario": "s", "summary": s})
    assert "| deterministic action within 1% of a bound | 50.0% | 50.0% |" in table
    assert "| interaction (gap − water − air) | | +0.50 |" in table
    with pytest.raises(ValueError, match="must both be"):
        residual.summarise(a, floor[:1], None, np.array([0, 1]), *BOUNDS, costs)


@pytest.mark.parametrize(
    "scenario, env, floor_policy, water",
    [
        ("sb1-summer", {}, "floor", 1.0),  # the sbsim profile: its searched floor is the corner 355 K, 285 K: (+1, -1)
        # the realistic profile in a box whose floor was not searched (its searched one is hourly): min-action (-1, -1)
        ("sb1-realistic-winter", {"water_bounds_k": (310.0, 354.0)}, "min-action", -1.0),
    ],
)
def test_a_stub_policy_one_dimension_off_the_floor(scenario, env, floor_policy, water):
    """The floor's water and the top of the air range: all of the gap is the air's, the swapped days are the
    floor's and the policy's own to the bit, the distance is the air range (15 K)."""
    from sbdata.provenance import eval_config
    from sbdata.study.residual_day import diagnose_day

    config = eval_config(scenario, env)
    act = lambda obs: np.tile([water, 1.0], (len(obs), 1))  # noqa: E731
    sample = lambda obs: np.stack([np.where(np.arange(len(obs)) % 2 == 0, 1.0, 0.0), np.zeros(len(obs))], 1)  # noqa: E731
    out = diagnose_day(config, act, sample, samples=4)
    s = out["summary"]
    assert out["floor_policy"] == floor_policy and s["steps"] == 288 and len(out["per_step"]) == 288
    assert s["deterministic_saturation"]["at_bound"] == [1.0, 1.0]
    assert s["deterministic_saturation"]["at_floor_bound"] == [1.0, 0.0]
    assert s["sampled_saturation"]["at_bound"] == [0.5, 0.0]
    assert s["distance"]["k"]["mean"] == pytest.approx([0.0, 15.0])
    assert s["distance"]["action"]["mean"] == pytest.approx([0.0, 2.0])
    sw, days = s["swap"], out["days"]
    assert days["policy_water_floor_air"] == days["floor"]
    assert days["floor_water_policy_air"] == days["policy"]
    assert sw["water_usd"] == 0.0 and sw["air_usd"] == sw["gap_usd"] and sw["interaction_usd"] == 0.0
    assert out["per_step"][0]["setpoints_k"] == [355.0 if water > 0 else 310.0, 300.0]


def _pinned_sac(path: Path, mu: tuple[float, float], logstd: float) -> Path:
    """A d3rlpy SAC for sb1-summer whose actor outputs mean `mu` (before the tanh) and log-std `logstd` in every
    state, saved as a run folder (final.d3 and config.json)."""
    import torch

    from sbdata.d3rlpy_support import import_d3rlpy
    from sbdata.env import SB1Env

    d3rlpy = import_d3rlpy()
    torch.manual_seed(0)
    sac = d3rlpy.algos.SACConfig().create(device="cpu")
    sac.build_with_env(SB1Env(scenario="sb1-summer"))
    policy = sac.impl.modules.policy
    with torch.no_grad():
        policy._mu.weight.zero_()
        policy._mu.bias.copy_(torch.tensor(mu))
        policy._logstd.weight.zero_()
        policy._logstd.bias.fill_(logstd)
    path.mkdir()
    sac.save(str(path / "final.d3"))
    (path / "config.json").write_text(json.dumps({"algorithm": "sac", "scenario": "sb1-summer", "env": {}}))
    return path


def test_a_sac_model_whose_output_is_pinned(tmp_path):
    """Water's mean at +5 (tanh 0.99991: at the floor's bound), air's at 0 (292.5 K, mid-range): the command's
    JSON and table say so, and the samples (std e^-6) sit where the mean does."""
    run = _pinned_sac(tmp_path / "run", (5.0, 0.0), -6.0)
    out, md = tmp_path / "d.json", tmp_path / "d.md"
    assert main(["study", "residual", str(run), "--samples", "4", "--out", str(out), "--markdown", str(md)]) == 0
    d = json.loads(out.read_text())
    s = d["summary"]
    assert d["scenario"] == "sb1-summer" and d["model_kind"] == "d3"
    assert s["deterministic_saturation"]["at_bound"] == [1.0, 0.0]
    assert s["deterministic_saturation"]["at_floor_bound"] == [1.0, 0.0]
    assert s["sampled_saturation"]["at_bound"] == [1.0, 0.0] and s["samples_per_step"] == 4
    assert s["distance"]["k"]["mean"][0] == pytest.approx(-22.5 * (1 - np.tanh(5.0)), abs=1e-4)
    assert s["distance"]["k"]["mean"][1] == pytest.approx(7.5, abs=1e-4)  # 292.5 K against the floor's 285 K
    sw = s["swap"]
    assert sw["water_usd"] + sw["air_usd"] + sw["interaction_usd"] == pytest.approx(sw["gap_usd"], abs=1e-9)
    assert abs(sw["water_usd"]) < 0.05  # 0.002 K below 355 K costs next to nothing
    assert "| deterministic action within 1% of a bound | 100.0% | 0.0% |" in md.read_text()


def test_the_shipped_policy_on_the_field_it_was_trained_on():
    """policies/sac-sb1-summer-v1 trained on sbdata 0.1's conditioned field (its card: env {}, when that was the
    default; its floor_usd is min-action's there): its day is the card's last evaluation, interior in both
    dimensions, and the whole gap is the water's."""
    from sbdata.study.residual_day import diagnose

    card = json.loads((ROOT / "policies" / "sac-sb1-summer-v1" / "card.json").read_text())
    d = diagnose(ROOT / "policies" / "sac-sb1-summer-v1", env={"reset": "conditioned"}, samples=8)
    s = d["summary"]
    assert d["floor_policy"] == "min-action"
    assert s["swap"]["costs_usd"]["floor"] == pytest.approx(card["floor_usd"], abs=1e-6)
    assert s["swap"]["costs_usd"]["policy"] == pytest.approx(card["evaluation"]["last"]["total_cost_usd"], abs=0.01)
    assert s["deterministic_saturation"]["at_bound"] == [0.0, 0.0]
    assert s["swap"]["air_usd"] == pytest.approx(0.0, abs=1e-3)


def test_bounds_are_a_study_axis_that_reaches_the_env_and_the_run_id(tmp_path):
    spec = read_spec(ROOT / "eval" / "residual.toml")
    runs = spec.runs()
    assert [r.seed for r in runs] == [0, 1, 2] and {r.scenario for r in runs} == {"sb1-winter"}
    env, params = runs[0].env_settings()
    assert env == {"water_bounds_k": [310.0, 365.0], "air_bounds_k": [280.0, 300.0]} and params == {"buffer": "empty"}
    cfg = runs[0].train_config()
    from sbdata.provenance import eval_config

    sc = eval_config(cfg.scenario, cfg.env).resolve()
    assert sc.water_bounds_k == (310.0, 365.0) and sc.air_bounds_k == (280.0, 300.0)
    text = (ROOT / "eval" / "residual.toml").read_text()
    default = tmp_path / "default.toml"
    default.write_text(text.replace("air_bounds_k = [280.0, 300.0]", "air_bounds_k = [285.0, 300.0]"))
    assert read_spec(default).runs()[0].run_id != runs[0].run_id
    beyond = tmp_path / "beyond.toml"
    beyond.write_text(text.replace("air_bounds_k = [280.0, 300.0]", "air_bounds_k = [270.0, 300.0]"))
    with pytest.raises(StudySpecError, match="air_bounds_k .* is not allowed"):
        read_spec(beyond)


def test_study_plan_lists_the_runs(capsys):
    assert main(["study", "plan", str(ROOT / "eval" / "residual.toml")]) == 0
    out = capsys.readouterr().out
    assert "study residual: 3 runs" in out and out.count("sac-widened-bounds-sb1-winter-s") == 3
    assert main(["study", "plan", str(ROOT / "eval" / "residual.toml"), "--json"]) == 0
    assert len(json.loads(capsys.readouterr().out)) == 3
