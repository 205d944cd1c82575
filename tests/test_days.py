"""More than one day: the day-to-day weather model, runs of many days, day sampling with held-out days."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import scipy.sparse as sp

from sbdata.scenarios import ScenarioError, get_scenario
from sbdata.sim.inputs.clock import parse_time
from sbdata.sim.inputs.weather import DailyWeather


def test_daily_weather_is_continuous_reproducible_and_around_its_climate():
    w = DailyWeather(273.15, 283.15, seed=3)
    t = parse_time("2023-01-02T00:00", "US/Pacific") + np.arange(0, 60 * 86400, 300.0)
    temp = w.temperature(t)
    assert np.abs(np.diff(temp)).max() < 0.5, "no jumps at midnight or noon"
    assert np.array_equal(temp, DailyWeather(273.15, 283.15, seed=3).temperature(t))
    assert not np.array_equal(temp, DailyWeather(273.15, 283.15, seed=4).temperature(t))
    days = temp.reshape(60, 288)
    np.testing.assert_allclose(days[:, 0], w.temperature(t[::288]))  # midnight = the day's low
    assert days.mean() == pytest.approx(278.15, abs=2.5) and days.mean(axis=1).std() > 0.5
    low, high = w.extremes()
    assert np.all(high - low >= 1.0)
    # a date's weather does not depend on which other days are simulated
    later = t[288 * 30 :]
    np.testing.assert_array_equal(w.temperature(later), temp[288 * 30 :])


def test_the_day_families_split_their_days():
    sc = get_scenario("sb1-winter-days")
    dates = sc.sampled_dates()
    assert len(dates) == 28 and len(sc.training_dates()) == 21 and len(sc.held_out_dates()) == 7
    assert set(sc.training_dates()).isdisjoint(sc.held_out_dates())
    drawn = {sc.episode_date(s) for s in range(1000, 1175)}
    assert drawn <= set(sc.training_dates()) and len(drawn) >= 20
    assert sc.episode_date(7) == sc.episode_date(7)
    week = get_scenario("sb1-winter-week")
    assert week.days == 7 and week.start_local[:10] not in dates and week.reset_key() == sc.reset_key()
    assert week.network_name() == sc.network_name()


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"run_start": "2023-03-01", "start_local": "2023-03-01T00:00", "run_days": 20, "sample_days": 20}, "daylight"),
        ({"run_days": 5, "sample_days": 28}, "day sampling needs"),
        ({"start_local": "2023-06-01T00:00"}, "not all within the run"),
        ({"reset": "conditioned"}, "operational reset"),
    ],
)
def test_bad_runs_are_named(changes, message):
    with pytest.raises(ScenarioError, match=message):
        get_scenario("sb1-winter-days", **changes)


@pytest.fixture(scope="module")
def tiny_days(tmp_path_factory):
    """A tiny calibrated building with a 3-day run (1 day of spin-up), 2 sampled days, at grid fidelity."""
    import os

    cache = tmp_path_factory.mktemp("days-cache")
    old = os.environ.get("SBDATA_CACHE")
    os.environ["SBDATA_CACHE"] = str(cache)
    sc = get_scenario(
        "sb1-winter-days", plan_scale=0.15, run_days=3, sample_days=2, held_out_every=2, spinup_days=1, zone_modes=0
    )  # node means only: the tests that fit modes ask for them
    yield sc
    if old is None:
        os.environ.pop("SBDATA_CACHE", None)
    else:
        os.environ["SBDATA_CACHE"] = old


def test_day_sampling_resets_each_episode_on_its_own_day(tiny_days):
    from sbdata.env import ActionError, SB1Env, SB1VectorEnv  # noqa: F401
    from sbdata.scenarios import grid_run_fields

    sc = tiny_days
    fields = grid_run_fields(sc)
    assert fields.shape[0] == 3 and not np.array_equal(fields[0], fields[1])
    vec = SB1VectorEnv(num_envs=2, scenario=sc, fidelity="grid")
    vec.reset(seed=0, options={"dates": sc.sampled_dates()})
    assert vec.core.episode_date == sc.sampled_dates()
    t = vec.core.state.t
    assert t[1] - t[0] == 86400.0
    np.testing.assert_array_equal(vec.core.state.temp[1], fields[1])
    vec.reset(seed=[5, 6])  # drawn from the seeds: training dates only
    assert set(vec.core.episode_date) <= set(sc.training_dates())
    with pytest.raises(ScenarioError, match="is not one of"):
        vec.reset(seed=0, options={"dates": ["2023-01-02", "2024-01-01"]})
    env = SB1Env(scenario=sc, fidelity="grid")
    _, info = env.reset(seed=1, options={"date": sc.held_out_dates()[0]})
    assert info["local_time"].startswith(sc.held_out_dates()[0])
    with pytest.raises(ScenarioError, match="no day sampling"):
        SB1Env(scenario="sb1-summer", plan_scale=0.15, calibrated=False, fidelity="grid").reset(
            seed=0, options={"date": "2023-07-06"}
        )


def test_evaluation_on_held_out_dates_and_per_date_references(tiny_days):
    from sbdata.env import make_config
    from sbdata.provenance import evaluation_dates, mean_references, reference_days, training_dates

    config = make_config(scenario=tiny_days, fidelity="grid")
    assert evaluation_dates(config) == tiny_days.held_out_dates() == ["2023-01-03"]
    assert training_dates(config) == ["2023-01-02"]
    one = reference_days(config, date="2023-01-03")
    assert one["floor"]["date"] == "2023-01-03" and one["floor_policy"] == "min-action"
    mean = mean_references(config, ["2023-01-02", "2023-01-03"])
    both = [reference_days(config, date=d)["schedule"]["total_cost_usd"] for d in ("2023-01-02", "2023-01-03")]
    assert mean["schedule"]["total_cost_usd"] == pytest.approx(np.mean(both))


def test_trainers_and_evaluate_report_held_out_and_training_dates(tiny_days, tmp_path, capsys):
    import json

    from sbdata.agents import load_agent
    from sbdata.env import make_config
    from sbdata.scoring import evaluate_agent, format_record
    from sbdata.train.online import SACTrainConfig, train_sac

    cfg = SACTrainConfig(
        scenario=tiny_days, env={"fidelity": "grid"}, buffer="empty", iterations=1, updates_per_iteration=2,
        batch_size=32, hidden_units=(8,), eval_every=1, checkpoint_every=1, converged_last_k=1,
    )  # fmt: skip
    summary = train_sac(cfg, tmp_path / "sac")
    reference = json.loads((tmp_path / "sac" / "reference.json").read_text())
    assert reference["dates"] == tiny_days.held_out_dates() and reference["training"]["dates"] == ["2023-01-02"]
    train = summary["last"]["training_days"]
    assert train["gap_to_floor_usd"] == pytest.approx(
        train["total_cost_usd"] - reference["training"]["floor"]["total_cost_usd"]
    )
    assert summary["converged"]["training_days_total_cost_usd"] == pytest.approx(train["total_cost_usd"])
    assert summary["last"]["gap_to_floor_usd"] == pytest.approx(
        summary["last"]["total_cost_usd"] - reference["floor"]["total_cost_usd"]
    )
    config = make_config(scenario=tiny_days, fidelity="grid")
    record = evaluate_agent(load_agent("schedule", config, 53), config)
    assert record["summary"]["held_out"]["dates"] == tiny_days.held_out_dates()
    assert record["summary"]["training_days"]["dates"] == ["2023-01-02"]
    assert "held-out days (1 dates, 2023-01-03" in format_record(record)


def test_the_floor_of_a_day_sampling_scenario_is_measured_on_a_date(tiny_days):
    from sbdata.env import make_config
    from sbdata.floor import measure_floor

    config = make_config(scenario=tiny_days, fidelity="grid")
    result = measure_floor(config, date="2023-01-02")
    assert result["start_local"] == "2023-01-02T00:00" and result["floor_row"] == "min-action"
    default = measure_floor(config)
    assert default["start_local"] == "2023-01-03T00:00"  # the first held-out date
    with pytest.raises(ValueError, match="applies to day-sampling scenarios"):
        measure_floor(make_config(scenario="sb1-summer", plan_scale=0.15, calibrated=False), date="2023-07-06")


def test_fit_across_days_checks_every_held_out_date(tiny_days, tmp_path):
    import json

    from sbdata.fit_zone import days_table, run_fit_days
    from sbdata.sim.thermal.zone_model import ZoneParams

    week = tiny_days.replace(name="tiny-week", start_local="2023-01-03T00:00", days=2, sample_days=0)
    report = run_fit_days(tiny_days, week, tmp_path, progress=False)
    assert "| held out |" in days_table(report) and "week from 2023-01-03" in days_table(report)
    assert report["fit_dates"] == tiny_days.training_dates()
    held = [d for d in report["days"] if not d["used_in_fit"]]
    assert {d["date"] for d in held} == set(tiny_days.held_out_dates()) and len(held) == 4  # four policies
    assert all(np.isfinite(d["zone_temp_rmse_k"]) and np.isfinite(d["cost_rel_err"]) for d in report["days"])
    assert {r["policy"] for r in report["week"]["rows"]} == {"schedule", "min-action", "max-action", "random-hourly"}
    assert all("worst_day_cost_rel_err" in r for r in report["week"]["rows"])
    ZoneParams.load(tmp_path / report["network"])
    with np.load(tmp_path / "reset" / f"{tiny_days.reset_key()}.npz") as d:
        assert d["nodes"].shape[0] == 3  # one node field per day of the run
    assert json.loads((tmp_path / "zone" / f"{tiny_days.network_name()}-report.json").read_text())["scenario"]


def test_fit_across_days_with_modes_carries_them_into_the_reset_states(tiny_days, tmp_path):
    """`sbdata fit-zone --modes N`: the network's state has N modes a zone, and the stored reset states too."""
    from sbdata.fit_zone import run_fit_days
    from sbdata.scenarios import build
    from sbdata.sim.thermal.zone_model import MODE_LAYER, ZoneParams

    one = tiny_days.replace(zone_modes=1)  # `--modes 1`: the network and its states carry the modes in their names
    assert one.network_name() == tiny_days.network_name() + "-modes1"
    assert one.reset_states_name() == tiny_days.reset_key() + "-modes1" == one.reset_key() + "-modes1"
    report = run_fit_days(one, None, tmp_path, work_dir=tmp_path / "work", progress=False)
    params = ZoneParams.load(tmp_path / report["network"])
    n_zones = params.bq.shape[1]
    assert params.n_modes == n_zones and (params.node_layer == MODE_LAYER).sum() == n_zones
    assert report["modes_per_zone"] == 1 and report["nodes"] == params.n_nodes
    assert report["zones_without_modes"] == params.meta["zones_without_modes"]
    assert np.abs(np.linalg.eigvals(params.a.toarray())).max() <= 1.0 + 1e-9
    with np.load(tmp_path / "reset" / f"{one.reset_states_name()}.npz") as d:
        assert d["nodes"].shape == (3, params.n_nodes)
    assert sorted(p.name for p in (tmp_path / "work").glob("modes-*.npz")) == [f"modes-{one.reset_key()}-1.npz"]
    zone = build(one, fidelity="zone", zone_params=params)
    assert zone.thermal.params.n_modes == n_zones
    assert all(np.isfinite(d["zone_temp_rmse_k"]) for d in report["days"])
    # The network is written without the modes' cell weights (they stay in the work folder): it steps its
    # stored reset states as they are, and refuses, naming the fix, to project a grid field.
    assert params.modes is None
    saved = sp.load_npz(tmp_path / "work" / f"modes-{one.reset_key()}-1.npz")
    assert saved.shape[0] == n_zones
    with np.load(tmp_path / "reset" / f"{one.reset_states_name()}.npz") as d:
        state = zone.thermal.initial(d["nodes"][0], 1)
    with_weights = build(one, fidelity="zone", zone_params=dataclasses.replace(params, modes=saved))
    q, out_k = np.full((1, n_zones), 500.0), np.full(1, 280.0)
    np.testing.assert_array_equal(
        zone.thermal.advance(state, q, out_k)[0], with_weights.thermal.advance(state, q, out_k)[0]
    )
    with pytest.raises(ValueError, match="saved without their cell weights.*fit-zone --modes"):
        zone.thermal.field_to_nodes(np.full(zone.floorplan.shape, 290.0))
    # Reset states stored for another network (a stale cache) are refused by name, not stepped.
    from sbdata.scenarios import cache_dir, day_reset_fields

    cached = cache_dir() / "reset" / f"{one.reset_states_name()}.npz"
    np.savez_compressed(cached, nodes=np.full((3, params.n_nodes - n_zones), 290.0))
    try:
        with pytest.raises(
            ScenarioError, match=f"do not fit its zone network of {params.n_nodes}.*fit-zone {one.name} --modes 1`"
        ):
            day_reset_fields(one, zone)
        with np.load(tmp_path / "reset" / f"{one.reset_states_name()}.npz") as d:
            np.savez_compressed(cached, nodes=d["nodes"])
        assert day_reset_fields(one, zone).shape == (3, params.n_nodes)
        # Installed (network and states in the cache), a user's env resets and steps on its held-out date.
        from sbdata.env import SB1Env

        network = cache_dir() / "zone" / f"{one.network_name()}.npz"
        network.parent.mkdir(exist_ok=True)
        network.write_bytes((tmp_path / report["network"]).read_bytes())
        env = SB1Env(scenario=one, fidelity="zone")
        obs, _ = env.reset(seed=0, options={"date": one.held_out_dates()[0]})
        assert env.core.state.temp.shape == (1, params.n_nodes)
        for _ in range(3):
            obs, reward, *_ = env.step(np.zeros(2, np.float32))
        assert np.isfinite(obs).all() and np.isfinite(reward)
    finally:
        cached.unlink()
        (cache_dir() / "zone" / f"{one.network_name()}.npz").unlink(missing_ok=True)


def test_fit_across_days_with_excitation_fits_on_the_identification_days_too(tiny_days, tmp_path):
    """`sbdata fit-zone --excitation`: each fitting date is recorded under the excitation policies as well."""
    from sbdata.fit_zone import EXCITATION_SPREADS_K, run_fit_days
    from sbdata.sim.thermal.zone_model import ZoneParams

    work = tmp_path / "work"
    report = run_fit_days(tiny_days, None, tmp_path, work_dir=work, progress=False, excitation=True)
    params = ZoneParams.load(tmp_path / report["network"])
    assert report["excitation"] and params.meta["excitation_spreads_k"] == list(EXCITATION_SPREADS_K)
    assert len(list(work.glob("*-excitation.npz"))) == len(report["fit_dates"])
    assert np.abs(np.linalg.eigvals(params.a.toarray())).max() <= 1.0 + 1e-9
    assert {d["policy"] for d in report["days"]} == {"schedule", "min-action", "max-action", "random-hourly"}
    plain = run_fit_days(tiny_days, None, tmp_path / "plain", work_dir=work, progress=False)
    assert ZoneParams.load(tmp_path / "plain" / plain["network"]).a.nnz and not plain["excitation"]
    assert not np.allclose(ZoneParams.load(tmp_path / "plain" / plain["network"]).a.toarray(), params.a.toarray())


def test_more_modes_than_the_snapshots_allow_are_refused_before_any_grid_run(tiny_days, tmp_path):
    from sbdata.fit_zone import run_fit_days

    with pytest.raises(ValueError, match="modes a zone: the .* snapshots and the smallest zone's"):
        run_fit_days(tiny_days.replace(zone_modes=10_000), None, tmp_path / "out", work_dir=tmp_path / "work",
                     progress=False)  # fmt: skip
    assert not (tmp_path / "out").exists() and not (tmp_path / "work").exists()


@pytest.mark.parametrize("flag", [["--modes", "2"], ["--excitation"]])
def test_fit_zone_modes_and_excitation_are_refused_for_a_one_day_scenario(flag, tmp_path, capsys):
    from sbdata.cli import main

    with pytest.raises(SystemExit) as exit_:
        main(["fit-zone", "sb1-summer", *flag, "--out", str(tmp_path / "out")])
    assert exit_.value.code == 2
    assert "--modes and --excitation fit day-sampling scenarios" in capsys.readouterr().err
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("modes", [0, 2])
@pytest.mark.parametrize("climate", ["winter", "summer", "shoulder"])
def test_a_shipped_days_network_reruns_its_fit_report(climate, modes):
    """The env (`zone_modes=N`) runs the shipped network from its shipped reset states: its schedule day on a
    held-out date costs what `sbdata fit-zone` reported for that network, to the cent."""
    import json

    from sbdata.env import make_config
    from sbdata.provenance import rule_policy
    from sbdata.rollout import run_episodes
    from sbdata.scenarios import DATA_DIR

    sc = get_scenario(f"sb1-{climate}-days", zone_modes=modes)
    report_path = DATA_DIR / "zone" / f"{sc.network_name()}-report.json"
    if not report_path.exists():
        pytest.skip(f"no {modes}-mode network shipped for {sc.name}")
    report = json.loads(report_path.read_text())
    assert report["network"] == f"zone/{sc.network_name()}.npz" and report.get("modes_per_zone", 0) == modes
    date = sc.held_out_dates()[0]
    row = next(d for d in report["days"] if d["date"] == date and d["policy"] == "schedule")
    config = make_config(scenario=sc.name, zone_modes=modes)
    day = run_episodes(config, rule_policy("schedule", config), [0], [date])[0]
    assert day.total_cost_usd == pytest.approx(row["zone_cost_usd"], abs=0.005)


@pytest.mark.parametrize(
    ("flags", "modes", "excitation"),
    [
        ([], 2, True),
        (["--modes", "0"], 0, False),
        (["--no-excitation"], 2, False),
        (["--modes", "0", "--excitation"], 0, True),
    ],
)
def test_fit_zone_refits_a_days_scenarios_shipped_network_by_default(flags, modes, excitation, monkeypatch, tmp_path):
    """`sbdata fit-zone sb1-<climate>-days` fits what ships: the scenario's 2 modes a zone, with the
    identification days; `--modes 0` the node-mean network without them; either flag overrides."""
    import sbdata.fit_zone
    from sbdata.cli import main

    seen = []
    monkeypatch.setattr(
        sbdata.fit_zone,
        "run_fit_days",
        lambda sc, week, out, work, excitation: seen.append((sc, week, excitation)) or {},
    )
    assert main(["fit-zone", "sb1-summer-days", *flags, "--out", str(tmp_path)]) == 0
    ((sc, week, used),) = seen
    assert (sc.zone_modes, week.zone_modes, used) == (modes, modes, excitation) and week.name == "sb1-summer-week"


def test_a_per_date_floor_search_writes_each_date_and_takes_up_what_an_earlier_one_finished(tiny_days, tmp_path,
                                                                                             monkeypatch):  # fmt: skip
    """The search itself is `search_floor`'s (tests/test_floor.py); here it is a stand-in that records its dates."""
    import json
    from dataclasses import asdict

    import sbdata.floor_search as fs
    from sbdata.env import make_config
    from sbdata.floor_store import floor_path
    from sbdata.policies import make_policy

    searched = []

    def search(config, limit, settings, progress, date):
        if date in stop_on:
            raise KeyboardInterrupt
        searched.append(date)
        return {"settings": asdict(settings), "water_k": [330.0] * 24, "air_k": [290.0] * 24, "limit": limit}

    stop_on: set = set()
    monkeypatch.setattr(fs, "search_floor", search)
    monkeypatch.setattr(fs, "confirm_on_grid", lambda config, found, date: {"date": date})
    config = make_config(scenario=tiny_days, fidelity="grid")
    quick, other = fs.SearchSettings(generations=1), fs.SearchSettings(generations=1, seed=2)
    assert fs.search_dates(config) == fs.search_dates(config, every_training_date=True) == ["2023-01-03", "2023-01-02"]
    fs.run_date_floor_search(config, tmp_path, quick, grid=False)
    path = floor_path(config, tmp_path)
    written = json.loads(path.read_text())["dates"]
    assert sorted(written) == sorted(searched) == ["2023-01-02", "2023-01-03"]
    assert written["2023-01-02"]["schedule"]["date"] == "2023-01-02"  # each date against its own schedule day

    searched.clear()
    again = fs.run_date_floor_search(config, tmp_path, quick, grid=False)
    assert searched == [] and again["dates"] == written == json.loads(path.read_text())["dates"]

    stop_on.add("2023-01-02")  # other settings: neither earlier date counts; Ctrl-C on the second
    with pytest.raises(KeyboardInterrupt):
        fs.run_date_floor_search(config, tmp_path, other, grid=False)
    kept = json.loads(path.read_text())["dates"]
    assert list(kept) == searched == ["2023-01-03"] and kept["2023-01-03"]["constrained"]["settings"]["seed"] == 2
    stop_on.clear()
    searched.clear()
    resumed = fs.run_date_floor_search(config, tmp_path, other, grid=True)  # the held-out date unconfirmed: redone
    assert sorted(searched) == ["2023-01-02", "2023-01-03"]
    assert resumed["dates"]["2023-01-03"]["constrained"]["grid"] == {"date": "2023-01-03"}
    assert "grid" not in resumed["dates"]["2023-01-02"]["constrained"]  # a training date is not confirmed

    held_only = {"dates": {"2023-01-03": resumed["dates"]["2023-01-03"]}}
    monkeypatch.setattr(type(config), "searched_floors", lambda self: held_only)
    sc = config.resolve()
    policy = make_policy("floor", fs.Bounds(sc.water_bounds_k, sc.air_bounds_k), config=config)
    assert policy(np.zeros((1, 1)), np.array([sc.date_start_utc("2023-01-03")])).shape == (1, 2)
    with pytest.raises(ValueError, match="no searched floor for 2023-01-02: searched on 1 dates; .*--every-training"):
        policy(np.zeros((1, 1)), np.array([sc.date_start_utc("2023-01-02")]))
