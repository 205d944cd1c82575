"""`sbdata floor`: the Table 1 deterministic rows of a scenario, through the real entry point."""

from __future__ import annotations

import json

import numpy as np
import pytest

from sbdata.cli import main
from sbdata.env import make_config
from sbdata.floor import format_floor, measure_floor


def test_floor_rows_and_decomposition(tiny_env):
    result = measure_floor(make_config(**tiny_env))
    rows = {r["row"]: r for r in result["rows"]}
    assert list(rows) == [
        "schedule",
        "schedule-sbsim",
        "min-action",
        "min-action-300K",
        "min-action-290K",
        "best-constant",
    ]
    # the scan includes the min-action setpoints, so the best constant day can only be cheaper
    assert rows["best-constant"]["total_cost_usd"] <= rows["min-action"]["total_cost_usd"] + 1e-9
    floor = rows["min-action"]
    assert result["floor_usd_per_day"] == floor["total_cost_usd"]
    for r in rows.values():
        if "error" in r:
            continue
        assert r["total_cost_usd"] == pytest.approx(r["electricity_cost_usd"] + r["gas_cost_usd"])
        parts = r["fans_cost_usd"] + r["ahu_thermal_cost_usd"] + r["pump_cost_usd"]
        assert parts == pytest.approx(r["electricity_cost_usd"], rel=1e-9)
        assert r["gap_to_floor_usd"] == pytest.approx(r["total_cost_usd"] - floor["total_cost_usd"])
    assert rows["min-action-300K"]["water_bounds_k"] == [300.0, 355.0]
    assert "water_temp 290.000 K < outside_temp" in rows["min-action-290K"]["error"]
    assert rows["schedule"]["water_bounds_k"] == [310.0, 355.0]
    assert "min-action-290K | 290-355 | error" in format_floor(result)


def test_floor_cli_json(tiny_env, capsys):
    main(["floor", "--plan-scale", str(tiny_env["plan_scale"]), "--uncalibrated", "--json"])
    result = json.loads(capsys.readouterr().out)
    assert result["scenario"] == "sb1-summer" and not result["calibrated"]
    assert result["rows"][2]["row"] == "min-action"


def test_the_floor_search_hint_names_the_same_building_and_parses(tiny_env, capsys):
    import shlex

    from sbdata.cli import build_parser

    main(["floor", "--plan-scale", "0.15", "--uncalibrated", "--fidelity", "grid"])
    out = capsys.readouterr().out
    hint = out.split("min-action stands in (`")[1].split("`")[0]
    assert hint == "sbdata floor-search --scenario sb1-summer --plan-scale 0.15 --uncalibrated"  # no --fidelity
    args = build_parser().parse_args(shlex.split(hint)[1:])  # the hint is a command the CLI accepts
    assert (args.command, args.plan_scale, args.uncalibrated) == ("floor-search", 0.15, True)
    # on this tiny building the schedule beats min-action; no search ran, so none "missed" it
    assert f"warning: schedule costs less than the floor with comfort held: search the floor: `{hint}`" in out
    assert "missed" not in out


def test_floor_cli_unknown_scenario(tiny_env, capsys):
    with pytest.raises(SystemExit) as e:
        main(["floor", "--scenario", "sb9", "--plan-scale", "0.15", "--uncalibrated"])
    assert e.value.code == 2
    assert "unknown scenario 'sb9'" in capsys.readouterr().err


@pytest.fixture()
def private_cache(tiny_env, tmp_path, monkeypatch):
    """A copy of the tiny building's cache, so a floor searched here does not change other tests' floor."""
    import os
    import shutil
    from pathlib import Path

    cache = tmp_path / "cache"
    shutil.copytree(Path(os.environ["SBDATA_CACHE"]) / "zone", cache / "zone")
    monkeypatch.setenv("SBDATA_CACHE", str(cache))
    return cache


def test_floor_search_is_no_worse_than_its_starts_and_becomes_the_floor(private_cache, capsys):
    from sbdata.floor_search import SearchSettings, run_floor_search
    from sbdata.floor_store import load_floors
    from sbdata.provenance import reference_days

    config = make_config(**TINY_KW)
    assert load_floors(config) is None
    result = run_floor_search(config, private_cache, SearchSettings(generations=3, popsize=6), grid=True)
    assert result["action_box"] == {"water_k": [310.0, 355.0], "air_k": [285.0, 300.0]}  # the box it searched
    for kind in ("unconstrained", "constrained"):
        found = result[kind]
        assert found["generations"] == 6 and len(found["water_k"]) == len(found["air_k"]) == 24
        starts = found["start_points"]
        limit = found["comfort_limit_pct"]
        eligible = [d for d in starts.values() if limit is None or d["comfort_violation_pct"] <= limit]
        assert found["day"]["total_cost_usd"] <= min(d["total_cost_usd"] for d in eligible) + 1e-9
        assert set(found["grid"]) == {"searched", "min-action", "schedule"}
    constrained = result["constrained"]
    assert constrained["comfort_limit_pct"] == pytest.approx(result["schedule"]["comfort_violation_pct"])
    assert constrained["feasible"] and constrained["day"]["comfort_violation_pct"] <= constrained["comfort_limit_pct"]
    assert result["unconstrained"]["day"]["total_cost_usd"] <= constrained["day"]["total_cost_usd"] + 1e-9
    stored = load_floors(config)
    assert stored["constrained"]["day"]["total_cost_usd"] == constrained["day"]["total_cost_usd"]
    assert "episode_return" not in json.dumps(stored), "the file holds costs, which no reward setting changes"
    # the searched floor is now what `sbdata floor`, the references and the "floor" policy use
    floor = measure_floor(config)
    rows = {r["row"]: r for r in floor["rows"]}
    assert floor["floor_row"] == "searched-constrained" and floor["beats_the_floor"] == []
    assert rows["searched-constrained"]["total_cost_usd"] == pytest.approx(constrained["day"]["total_cost_usd"])
    reference = reference_days(config)
    assert reference["floor_policy"] == "floor"
    assert reference["floor"]["total_cost_usd"] == pytest.approx(constrained["day"]["total_cost_usd"])
    assert main(["floor", "--plan-scale", "0.15", "--uncalibrated"]) == 0
    assert "floor (searched-constrained)" in capsys.readouterr().out


def test_without_a_search_min_action_stands_in_and_cheaper_rows_are_named(tiny_env):
    result = measure_floor(make_config(**TINY_KW))
    assert result["floor_row"] == "min-action" and result["searched"] is None
    rows = {r["row"]: r for r in result["rows"]}
    limit = rows["schedule"]["comfort_violation_pct"]
    cheaper = [
        r["row"]
        for r in result["rows"]
        if "total_cost_usd" in r
        and r["water_bounds_k"] == [310.0, 355.0]
        and r["comfort_violation_pct"] <= limit
        and r["total_cost_usd"] < rows["min-action"]["total_cost_usd"] - 0.01
    ]
    assert result["beats_the_floor"] == cheaper


def test_hourly_policy_follows_the_local_hour():
    import numpy as np

    from sbdata.policies import Bounds
    from sbdata.policies.hourly import hourly_policy
    from sbdata.sim.inputs.clock import parse_time

    water = np.linspace(310.0, 355.0, 24)
    policy = hourly_policy(water, np.full(24, 285.0), Bounds())
    t = np.array([parse_time("2023-07-06T13:30", "US/Pacific"), parse_time("2023-07-06T00:05", "US/Pacific")])
    a = policy(np.zeros((2, 53)), t)
    np.testing.assert_allclose(a[:, 0], Bounds().to_action(water[[13, 0]], np.full(2, 285.0))[:, 0])
    np.testing.assert_allclose(a[:, 1], -1.0)


def test_zone_modes_reach_the_env_and_the_hints():
    from sbdata.cli import build_parser
    from sbdata.commands.env_args import env_config, env_flags

    assert env_config(build_parser().parse_args(["floor", "--scenario", "sb1-summer-days"])).resolve().zone_modes == 2
    args = build_parser().parse_args(["floor", "--scenario", "sb1-summer-days", "--zone-modes", "0"])
    assert env_flags(args) == "--scenario sb1-summer-days --zone-modes 0"
    sc = env_config(args).resolve()
    assert sc.zone_modes == 0 and sc.network_name().endswith("-days-operational")
    with pytest.raises(SystemExit):
        build_parser().parse_args(["floor", "--zone-modes", "-1"])


TINY_KW = {"plan_scale": 0.15, "calibrated": False}
REALISTIC_CLIMATES = ("winter", "summer", "shoulder")  # the realistic one-day scenarios whose floors ship


@pytest.mark.parametrize("climate", REALISTIC_CLIMATES)
def test_the_realistic_floors_hold_comfort_at_grid_fidelity(climate, private_cache):
    """The realistic building can hold comfort: its shipped constrained floor keeps the scenario's limit (95% of
    occupied zone-steps in the band) at zone fidelity and when confirmed on the grid, and says so."""
    from sbdata.env import EnvConfig

    config = EnvConfig(scenario=f"sb1-realistic-{climate}")
    found = config.searched_floors()["constrained"]
    assert found["comfort_limit_pct"] == config.resolve().comfort_limit_pct == 5.0 and found["feasible"]
    assert found["day"]["comfort_violation_pct"] <= 5.0
    assert found["grid"]["searched"]["comfort_violation_pct"] <= 5.0
    within = [d["total_cost_usd"] for d in found["start_points"].values() if d["comfort_violation_pct"] <= 5.0]
    assert within and found["day"]["total_cost_usd"] <= min(within)  # no start point that keeps the limit is cheaper


REALISTIC_WEEKS = ("winter", "summer", "shoulder")  # every realistic week ships its floor (docs/calibration.md)


@pytest.mark.parametrize(
    ("name", "zone_modes"),
    [(f"sb1-{climate}{kind}", None) for climate in ("summer", "winter", "shoulder") for kind in ("", "-days", "-week")]
    + [(f"sb1-{climate}{kind}", 0) for climate in ("summer", "winter", "shoulder") for kind in ("-days", "-week")]
    + [(f"sb1-realistic-{climate}{kind}", None) for climate in REALISTIC_CLIMATES for kind in ("", "-days")]
    + [(f"sb1-realistic-{climate}-week", None) for climate in REALISTIC_WEEKS],
)
def test_shipped_scenarios_find_their_searched_floors(name, zone_modes, private_cache, monkeypatch):
    """The package's floors are found by the digest of the scenario as it is now: a setting added to
    Scenario with a default (as the day-sampling ones and zone_modes were) must not orphan them, and the
    days scenarios' node-mean networks (`zone_modes=0`, their v1 and v2 datasets') keep floors of their own."""
    from sbdata.env import EnvConfig
    from sbdata.floor_store import floor_path, scenario_digest
    from sbdata.scenarios import DATA_DIR, SCENARIOS

    config = EnvConfig(scenario=name, zone_modes=zone_modes)
    if zone_modes is not None:
        assert scenario_digest(config) != scenario_digest(EnvConfig(scenario=name))
    path = floor_path(config)
    assert path is not None and path.parent == DATA_DIR / "floor", f"no searched floor ships for {name}"
    text = path.read_text()
    assert json.loads(text)["digest"] == scenario_digest(config)
    assert "episode_return" not in text and "capped" not in text, "a floor file holds no reward figures"
    digest = scenario_digest(config)
    assert scenario_digest(EnvConfig(scenario=name, zone_modes=zone_modes, reward_max_electricity_w=1e5)) == digest
    assert scenario_digest(EnvConfig(scenario=name, zone_modes=zone_modes, physics=config.resolve().physics)) == digest
    monkeypatch.setitem(SCENARIOS, name, SCENARIOS[name].replace(description="reworded"))
    assert scenario_digest(config) == digest
    monkeypatch.setitem(SCENARIOS, name, SCENARIOS[name].replace(evaluation_seed=1))
    assert scenario_digest(config) != digest


def test_floor_search_seeds_that_cma_would_not_repeat_are_refused(capsys):
    from sbdata.argtypes import SEED_MAX
    from sbdata.floor_search import SearchSettings

    for bad in (0, SEED_MAX):  # cma seeds 0 from the clock; the local run takes seed + 1
        with pytest.raises(ValueError, match=r"CMA-ES seed must be a whole number in \[1, 4294967294\]"):
            SearchSettings(seed=bad)
        with pytest.raises(SystemExit):
            main(["floor-search", "--seed", str(bad)])
        assert "argument --seed" in capsys.readouterr().err


def test_every_training_date_is_refused_where_a_scenario_has_one_start(tmp_path, capsys):
    with pytest.raises(SystemExit):
        main(["floor-search", "--scenario", "sb1-realistic-winter", "--every-training-date", "--out", str(tmp_path)])
    assert "--every-training-date: sb1-realistic-winter does not sample days" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []


def test_a_floor_is_searched_and_shown_for_a_box_of_its_own(tiny_env, capsys, tmp_path):
    """--water-bounds/--air-bounds name the action box: `sbdata floor` measures in it and its hint searches the
    same box; a box the devices do not accept is refused before anything is written."""
    import shlex

    from sbdata.cli import build_parser

    box = ["--water-bounds", "310", "365", "--air-bounds", "280", "300"]
    main(["floor", "--plan-scale", "0.15", "--uncalibrated", *box, "--json"])
    wide = json.loads(capsys.readouterr().out)
    main(["floor", "--plan-scale", "0.15", "--uncalibrated", "--json"])
    default = json.loads(capsys.readouterr().out)
    assert wide["rows"][2]["row"] == default["rows"][2]["row"] == "min-action"
    assert (wide["rows"][2]["water_bounds_k"], default["rows"][2]["water_bounds_k"]) == ([310, 365], [310, 355])
    main(["floor", "--plan-scale", "0.15", "--uncalibrated", *box])
    hint = capsys.readouterr().out.split("min-action stands in (`")[1].split("`")[0]
    assert hint.endswith("--uncalibrated") and "--water-bounds 310 365 --air-bounds 280 300" in hint
    args = build_parser().parse_args(shlex.split(hint)[1:])
    assert (args.water_bounds, args.air_bounds) == ([310.0, 365.0], [280.0, 300.0])
    with pytest.raises(SystemExit) as e:
        main(["floor-search", "--plan-scale", "0.15", "--uncalibrated", "--air-bounds", "300", "280",
              "--out", str(tmp_path / "out")])  # fmt: skip
    assert e.value.code == 2
    assert "air_bounds_k (300.0, 280.0) is not allowed" in capsys.readouterr().err
    assert not (tmp_path / "out").exists()


def test_the_constant_scan_spans_its_box_corner_to_corner():
    """The best-constant scan (and the floor search's start point from it) reaches the corners of whatever box it
    runs in: in a widened box the cheapest constant can be a corner the default box's scan never tried."""
    from sbdata.floor import scan_setpoints
    from sbdata.policies import Bounds

    water, air = scan_setpoints(Bounds((310.0, 355.0), (285.0, 300.0)))
    np.testing.assert_array_equal(water, np.arange(310.0, 355.1, 5.0))  # the default box: 5 K apart, as always
    np.testing.assert_array_equal(air, [285.0, 290.0, 295.0, 300.0])
    np.testing.assert_array_equal(scan_setpoints(Bounds((310.0, 355.0), (285.0, 300.0)), comfort=True)[1],
                                  np.arange(285.0, 300.1, 1.0))  # fmt: skip
    water, air = scan_setpoints(Bounds((310.0, 365.0), (280.0, 300.0)), comfort=True)
    assert (water[0], water[-1], air[0], air[-1]) == (310.0, 365.0, 280.0, 300.0)
    assert set(np.linspace(280.0, 300.0, 4)) <= set(air)  # the coarse row's points are in the comfort scan
