"""The Gymnasium env, the native vector env, observations and their errors (tiny plan, both fidelities)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import sbdata  # noqa: F401 - registers the ids
from sbdata.env import INFO_KEYS, ActionError, SB1Env, SB1VectorEnv
from sbdata.observations import FOURIER_NAMES, SBSIM_NAMES
from sbdata.scenarios import SCENARIOS, ScenarioError
from sbdata.sim.errors import SimulationError, WaterBelowOutsideError
from sbdata.sim.jit import PARALLEL_MIN_BATCH

MIN = np.array([-1.0, -1.0], np.float32)


def rollout(env, seed, actions):
    obs, _ = env.reset(seed=seed)
    out = [obs]
    for a in actions:
        obs, r, te, tr, info = env.step(a)
        out.append((obs, r, info["electricity_cost_usd"], info["mean_zone_temp_k"]))
    return out


@pytest.mark.parametrize("fidelity", ["zone", "grid"])
def test_check_env_passes(tiny_env, fidelity):
    env = gym.make("sbdata/SB1-v0", fidelity=fidelity, **tiny_env)
    check_env(env.unwrapped)


@pytest.mark.parametrize("scenario", ["sb1-winter-days", "sb1-summer-week"])
def test_check_env_passes_on_the_shipped_2_mode_networks(scenario):
    """The days scenarios and their weeks run their 2-mode networks by default, from shipped reset states
    that carry the modes (126 zones x 2 beside the nodes)."""
    env = gym.make("sbdata/SB1-v0", scenario=scenario)
    check_env(env.unwrapped)
    params = env.unwrapped.core.building.thermal.params
    assert params.n_modes == 2 * 126 and env.unwrapped.core.state.temp.shape == (1, params.n_nodes)


def test_registered_ids_and_spaces(tiny_env):
    env = gym.make("sbdata/SB1Winter-v1", **tiny_env)
    assert env.unwrapped.scenario.name == "sb1-winter"
    assert env.unwrapped.scenario.reward_max_electricity_w == 300_000.0
    for old in ("sbdata/SB1Winter-v0", "sbdata/SB1Shoulder-v0"):  # the ids of sbsim's 160 kW reward cap
        assert gym.make(old, **tiny_env).unwrapped.scenario.reward_max_electricity_w == 160_000.0
    assert gym.make("sbdata/SB1Shoulder-v1", **tiny_env).unwrapped.scenario.name == "sb1-shoulder"
    assert env.observation_space.shape == (53,) and env.observation_space.dtype == np.float32
    assert env.action_space == gym.spaces.Box(-1.0, 1.0, (2,), np.float32)
    assert np.all(np.isfinite(env.observation_space.low)) and np.all(np.isfinite(env.observation_space.high))
    fourier = gym.make("sbdata/SB1-v0", observation="fourier", **tiny_env)
    obs, _ = fourier.reset(seed=0)
    assert obs.shape == (61,) == (len(FOURIER_NAMES),)


def test_reset_observation_matches_sbsim(tiny_env):
    """Spec §8 at the SB1 start: time features in UTC, zone sensors at 0 K, boiler at its 360 K reset."""
    env = SB1Env(**tiny_env)
    obs, info = env.reset(seed=17321)
    f = dict(zip(SBSIM_NAMES, obs.tolist(), strict=True))
    assert f["hod_cos_000"] == pytest.approx(-0.2588, abs=1e-4) and f["hod_sin_000"] == pytest.approx(0.9659, abs=1e-4)
    assert f["dow_cos_000"] == pytest.approx(-0.9010, abs=1e-4) and f["dow_sin_000"] == pytest.approx(0.4339, abs=1e-4)
    assert f["cooling_request_count"] == pytest.approx(5.2)
    assert f["differential_pressure_setpoint"] == pytest.approx(-19.13, abs=0.01)
    assert f["supply_air_cooling_temperature_setpoint"] == pytest.approx(4.857, abs=1e-3)
    assert f["zone_air_temperature_sensor_h_285.00"] == 1.0
    assert f["supply_water_setpoint"] == pytest.approx((360 - 320.261985) / 15.4982, abs=1e-4)
    assert f["supply_air_flowrate_setpoint_h_0.00"] == 1.0
    assert f["num_occupants"] == pytest.approx(-125 / 126)
    assert info["local_time"] == "2023-07-06T00:00:00-07:00"
    obs, *_ = env.step(MIN)
    f = dict(zip(SBSIM_NAMES, obs.tolist(), strict=True))
    assert f["supply_water_setpoint"] == pytest.approx((310 - 320.261985) / 15.4982, abs=1e-4)
    assert f["supply_air_heating_temperature_setpoint"] == pytest.approx((285 - 289.329414) / np.sqrt(3.186769), 1e-4)
    assert f["zone_air_temperature_sensor_h_294.00"] == 1.0  # the 294 K start, read at setup


@pytest.mark.parametrize("fidelity", ["zone", "grid"])
def test_same_seed_same_trajectory_other_seed_differs(tiny_env, fidelity):
    env = SB1Env(fidelity=fidelity, days=1, **tiny_env)
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1, 1, (150, 2)).astype(np.float32)
    a, b, c = rollout(env, 5, actions), rollout(env, 5, actions), rollout(env, 6, actions)
    np.testing.assert_array_equal(a[0], b[0])
    for x, y in zip(a[1:], b[1:], strict=True):
        np.testing.assert_array_equal(x[0], y[0])
        assert x[1:] == y[1:]
    assert any(not np.array_equal(x[0], y[0]) for x, y in zip(a[1:], c[1:], strict=True))


def test_episode_truncates_and_info_is_complete(tiny_env):
    env = SB1Env(**tiny_env)
    env.reset(seed=1)
    for k in range(288):
        _, reward, terminated, truncated, info = env.step(MIN)
        assert not terminated and truncated == (k == 287)
        assert -1.0 <= reward <= 0.0
    assert set(INFO_KEYS) | {"local_time"} == set(info)
    assert info["discount"] == 0.9 and info["step"] == 288
    assert info["local_time"] == "2023-07-07T00:00:00-07:00"
    with pytest.raises(SimulationError, match="ended after 288 steps"):
        env.step(MIN)


def test_time_adaptive_reward_weights_apply_only_when_nobody_is_in(tiny_env):
    """Occupied steps keep the default 0.2/0.4/0.4; unoccupied steps use the unoccupied weights."""
    plain, adaptive = SB1Env(**tiny_env), SB1Env(reward_weights_unoccupied=(0.0, 0.7, 0.3), **tiny_env)
    plain.reset(seed=3)
    adaptive.reset(seed=3)
    seen = set()
    for _ in range(288):
        _, r0, *_, info = plain.step(MIN)
        _, r1, *_, info1 = adaptive.step(MIN)
        assert info1["C2"] == info["C2"] and info1["C3"] == info["C3"]
        occupied = bool(info["occupants"] > 0)
        seen.add(occupied)
        want = r0 if occupied else -(0.7 * info["C2"] + 0.3 * info["C3"])
        assert r1 == pytest.approx(want, rel=1e-12, abs=1e-15)
    assert seen == {True, False}
    with pytest.raises(ScenarioError, match="reward_weights_unoccupied must be three finite numbers"):
        SB1Env(reward_weights_unoccupied=(0.0, -1.0, 0.3), **tiny_env)


def test_the_reward_cap_sets_the_cost_term_and_leaves_true_costs(tiny_env):
    """C2 = (p_e min(P, cap) + p_g min(G, 400 kW)) / (p_e cap + p_g 400 kW) for the env's cap, above and
    below the building's draw; the true costs do not depend on it."""
    dt, gas_cap = 300.0, 400_000.0
    steps = {}
    for cap in (200_000.0, 1_000.0):
        env = SB1Env(reward_max_electricity_w=cap, **tiny_env)
        env.reset(seed=3)
        steps[cap] = [env.step(MIN)[-1] for _ in range(24)]
        for info in steps[cap]:
            p, g = float(info["electricity_rate_w"]), float(info["boiler_gas_w"])
            assert g > 0
            pe, pg = float(info["electricity_cost_usd"]) / (p * dt), float(info["gas_cost_usd"]) / (g * dt)
            want = (pe * min(p, cap) + pg * min(g, gas_cap)) / (pe * cap + pg * gas_cap)
            assert float(info["C2"]) == pytest.approx(want, rel=1e-9)
            assert float(info["electricity_cost_capped_usd"]) == pytest.approx(pe * min(p, cap) * dt, rel=1e-9)
    for a, b in zip(steps[200_000.0], steps[1_000.0], strict=True):
        assert a["electricity_rate_w"] > 1_000.0 and a["electricity_cost_usd"] == b["electricity_cost_usd"]


def test_unseeded_resets_follow_the_first_seed(tiny_env):
    env = SB1Env(**tiny_env)
    env.reset(seed=11)
    first = [env.reset()[1]["episode_seed"] for _ in range(3)]
    env.reset(seed=11)
    assert [env.reset()[1]["episode_seed"] for _ in range(3)] == first


@pytest.mark.parametrize("n", [3, PARALLEL_MIN_BATCH + 1])
def test_vector_env_equals_single_envs_step_for_step(tiny_env, n):
    """B sub-envs in one batched step (serial, or on threads from PARALLEL_MIN_BATCH) == B single envs
    seeded seed+i, across an autoreset."""
    vec = SB1VectorEnv(num_envs=n, **tiny_env)
    singles = [SB1Env(**tiny_env) for _ in range(n)]
    rng = np.random.default_rng(1)
    obs_v, _ = vec.reset(seed=40)
    obs_s = [e.reset(seed=40 + i)[0] for i, e in enumerate(singles)]
    np.testing.assert_array_equal(obs_v, np.stack(obs_s))
    for k in range(288 + 20):
        a = rng.uniform(-1, 1, (n, 2)).astype(np.float32)
        obs_v, r_v, te_v, tr_v, info_v = vec.step(a)
        if k == 288:  # next-step autoreset: reset obs, reward 0, no termination
            assert not tr_v.any() and not te_v.any() and (r_v == 0).all()
            obs_s = [e.reset()[0] for e in singles]
            np.testing.assert_array_equal(obs_v, np.stack(obs_s))
            continue
        steps = [e.step(a[i]) for i, e in enumerate(singles)]
        np.testing.assert_array_equal(obs_v, np.stack([s[0] for s in steps]))
        np.testing.assert_array_equal(r_v, [s[1] for s in steps])
        np.testing.assert_array_equal(tr_v, [s[3] for s in steps])
        np.testing.assert_array_equal(info_v["electricity_cost_usd"], [s[4]["electricity_cost_usd"] for s in steps])
    assert vec.observation_space.shape == (n, 53) and vec.action_space.shape == (n, 2)


def test_make_vec_uses_the_native_vector_env(tiny_env):
    vec = gym.make_vec("sbdata/SB1-v0", num_envs=2, vectorization_mode="vector_entry_point", **tiny_env)
    assert isinstance(vec.unwrapped, SB1VectorEnv)
    obs, _ = vec.reset(seed=0)
    assert obs.shape == (2, 53)


@pytest.mark.parametrize(
    ("action", "message"),
    [
        (np.array([np.nan, 0.0]), "finite"),
        (np.array([1.5, 0.0]), r"outside \[-1, 1\]"),
        (np.array([0.0, 0.0, 0.0]), "shape"),
    ],
)
def test_bad_actions_are_named(tiny_env, action, message):
    env = SB1Env(**tiny_env)
    env.reset(seed=0)
    with pytest.raises(ActionError, match=message):
        env.step(action)


def test_bad_vector_actions_are_named(tiny_env):
    vec = SB1VectorEnv(num_envs=2, **tiny_env)
    vec.reset(seed=0)
    with pytest.raises(ActionError, match=r"shape \(2, 2\)"):
        vec.step(np.zeros((3, 2)))
    with pytest.raises(ActionError, match=r"building 1"):
        vec.step(np.array([[0.0, 0.0], [0.0, -1.2]]))


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"scenario": "sb9"}, "unknown scenario 'sb9'"),
        ({"colour": "red"}, r"unknown environment keywords \['colour'\]"),
        ({"water_bounds_k": (250.0, 355.0)}, r"water_bounds_k \(250.0, 355.0\) is not allowed"),
        ({"air_bounds_k": (300.0, 290.0)}, "low < high"),
        ({"observation": "pixels"}, "unknown observation set"),
        ({"fidelity": "voxel"}, "unknown fidelity"),
        ({"days": 0}, "days must be"),
        ({"water_below_outside": "ignore"}, "'raise' or 'clip'"),
        ({"reward_max_electricity_w": 0.0}, "reward_max_electricity_w must be a positive number of watts"),
        ({"reward_max_electricity_w": "160 kW"}, "reward_max_electricity_w must be a positive number of watts"),
    ],
)
def test_bad_keywords_are_named(tiny_env, kwargs, message):
    with pytest.raises(ScenarioError, match=message):
        SB1Env(**{**tiny_env, **kwargs})


def test_an_env_replays_a_weather_file_named_by_its_bytes(tiny_env, weather_csv, tmp_path):
    from sbdata.cli import build_parser
    from sbdata.commands.env_args import env_config
    from sbdata.env import make_config
    from sbdata.provenance import environment_digest
    from sbdata.sim.inputs.weather import ReplayWeather

    warmer = tmp_path / "warmer.csv"  # the same file with every TempF (its last column) 9 °F = 5 K higher
    lines = weather_csv.read_text().splitlines()
    assert lines[0].split(",")[-1] == "TempF"

    def warm(line: str) -> str:
        rest, temp_f = line.rsplit(",", 1)
        return f"{rest},{float(temp_f) + 9.0}"

    warmer.write_text("\n".join([lines[0], *(warm(line) for line in lines[1:])]) + "\n")
    same = tmp_path / "same.csv"
    same.write_bytes(weather_csv.read_bytes())

    def outside(path) -> tuple[float, float]:
        env = SB1Env(**tiny_env, weather_csv=None if path is None else str(path))
        env.reset(seed=0)
        info = [env.step(MIN)[4] for _ in range(3)][-1]
        return info["outside_temp_k"], info["time_utc"]

    (t_moffett, when), (t_warmer, _) = outside(weather_csv), outside(warmer)
    assert t_moffett == pytest.approx(float(ReplayWeather.from_csv(weather_csv).temperature(np.array([when]))[0]))
    assert t_warmer == pytest.approx(t_moffett + 5.0)
    assert abs(t_moffett - outside(None)[0]) > 0.1, "the scenario's own sinusoid gives another temperature"
    digest = lambda p: environment_digest(make_config(**tiny_env, weather_csv=str(p)))  # noqa: E731
    assert digest(weather_csv) == digest(same) != digest(warmer) != environment_digest(make_config(**tiny_env))
    with pytest.raises(ScenarioError, match="weather_csv .*missing.csv' is not a file"):
        SB1Env(**tiny_env, weather_csv=str(tmp_path / "missing.csv"))
    args = build_parser().parse_args(["evaluate", "schedule", "--weather", str(weather_csv)])
    assert env_config(args).weather_csv == str(weather_csv)


def test_water_below_outside_raises_or_clips(tiny_env):
    """The paper's 290 K case: the water setpoint drops under the 15-20 °C outdoor air."""
    low = {"water_bounds_k": (290.0, 355.0)}
    env = SB1Env(**tiny_env, **low)
    env.reset(seed=0)
    with pytest.raises(WaterBelowOutsideError, match="water_temp 290.000 K < outside_temp"):
        for _ in range(288):
            env.step(MIN)
    clip = SB1Env(**tiny_env, **low, water_below_outside="clip")
    clip.reset(seed=0)
    flags = [clip.step(MIN)[4] for _ in range(288)]
    clipped = [i for i in flags if i["water_clipped"]]
    assert clipped and all(i["water_setpoint_k"] >= i["outside_temp_k"] for i in clipped)
    assert any(not i["water_clipped"] and i["water_setpoint_k"] == 290.0 for i in flags)


def test_zone_fidelity_needs_a_fitted_network(tmp_path, monkeypatch):
    monkeypatch.setenv("SBDATA_CACHE", str(tmp_path))
    with pytest.raises(ScenarioError, match=r"no fitted zone network .* `sbdata fit-zone sb1-summer --uncalibrated"):
        SB1Env(plan_scale=0.2, calibrated=False)
    # A network with modes is the scenario's own: no plan-wide network stands in for it.
    with pytest.raises(ScenarioError, match=r"no fitted zone network .* `sbdata fit-zone sb1-summer-days --modes 3`"):
        SB1Env(scenario="sb1-summer-week", zone_modes=3)
    with pytest.raises(ScenarioError, match="no zone network with 3 modes a zone for sb1-summer: networks with modes"):
        SB1Env(scenario="sb1-summer", zone_modes=3)
    with pytest.raises(ScenarioError, match="zone_modes must be a whole number >= 0, got -1"):
        SB1Env(scenario="sb1-summer", zone_modes=-1)


@pytest.mark.parametrize("name", sorted(SCENARIOS))
def test_shipped_scenarios_reward_caps_are_above_what_the_building_draws(name):
    """The most-drawing constant action (sbsim's building: coolest water, warmest supply air; the realistic one:
    mid supply air, its fans at full flow beside the cooling coil; docs/calibration.md) stays under the scenario's
    reward cap on its days, so the reward's cost term sees every watt."""
    from sbdata.scenarios import get_scenario

    sc = get_scenario(name)
    dates = sc.sampled_dates() or None
    n = len(dates) if dates else 1
    actions = np.repeat([[-1.0, 1.0], [-1.0, 0.0]], n, axis=0)
    env = SB1VectorEnv(num_envs=2 * n, scenario=name)
    env.reset(seed=[17321] * 2 * n, options=None if dates is None else {"dates": dates * 2})
    most = 0.0
    for _ in range(env.core.n_steps):
        info = env.step(actions)[-1]
        most = max(most, float(info["electricity_rate_w"].max()))
    assert 0.5 * sc.reward_max_electricity_w < most < sc.reward_max_electricity_w or name == "sb1-summer"
    assert most < sc.reward_max_electricity_w


def test_every_realistic_scenario_has_a_gymnasium_id():
    from sbdata.scenarios import SCENARIOS

    ids = {spec.kwargs["scenario"]: name for name, spec in gym.registry.items() if name.startswith("sbdata/")}
    realistic = sorted(n for n, s in SCENARIOS.items() if s.physics == "realistic")
    assert len(realistic) == 9 and all(n in ids for n in realistic)
    assert ids["sb1-realistic-shoulder-days"] == "sbdata/SB1RealisticShoulderDays-v0"
    assert ids["sb1-realistic-winter-week"] == "sbdata/SB1RealisticWinterWeek-v0"


@pytest.mark.parametrize(
    "env_id",
    ["sbdata/SB1RealisticWinter-v0", "sbdata/SB1RealisticSummer-v0", "sbdata/SB1RealisticShoulderDays-v0"],
)
def test_the_realistic_ids_run_their_shipped_networks_with_interior_mass(env_id):
    """The realistic scenarios' ids pass Gymnasium's checker on their shipped zone networks, which carry one
    interior-mass node per air node, from shipped reset states (a day-sampling one from its run's)."""
    from sbdata.sim.thermal.zone_model import MASS_LAYER

    env = gym.make(env_id)
    check_env(env.unwrapped)
    core = env.unwrapped.core
    params = core.building.thermal.params
    assert core.scenario.physics == "realistic" and core.building.terminals is not None
    assert params.n_mass == int(np.count_nonzero(params.node_layer == MASS_LAYER)) > 0
    cap = 90_000.0 if core.scenario.run_start else 60_000.0  # the day-to-day weather's hotter days: docs/calibration.md
    assert core.scenario.comfort_limit_pct == 5.0 and core.scenario.reward_max_electricity_w == cap
