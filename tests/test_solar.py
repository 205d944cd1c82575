"""Solar gains through façade windows (sbdata.sim.inputs.solar): upstream sbsim's solar test cases, physical
checks, the configuration's validation, the window areas of a plan and the weather file's sky cover."""

from __future__ import annotations

import dataclasses
import math
from datetime import UTC, datetime

import numpy as np
import pandas as pd
import pvlib
import pytest

from sbdata.sim.errors import WeatherError
from sbdata.sim.inputs import solar
from sbdata.sim.inputs.solar import SolarConfig
from sbdata.sim.plan.floorplan import preprocess_plan
from sbdata.sim.plan.plan_generator import generate_sb1_plan

from .conftest import SB1_START_UTC


def _epoch(*args) -> float:
    return datetime(*args, tzinfo=UTC).timestamp()


UPSTREAM_TIME = _epoch(2023, 7, 1, 19, 0)  # upstream's test instant: 2023-07-01 12:00 US/Pacific
UPSTREAM_SITE = {"latitude_deg": 37.4, "longitude_deg": -122.1}  # upstream's test site
WINTER_NOON = _epoch(2023, 12, 21, 20, 0)  # 12:00 PST


# --------------------------------------------------------------------------- upstream solar_radiation_test


def test_upstream_building_info_defaults():
    cfg = SolarConfig()
    assert (cfg.latitude_deg, cfg.longitude_deg, cfg.time_zone, cfg.altitude_m) == (
        37.4263,
        -122.0349,
        "US/Pacific",
        None,
    )
    assert cfg.plan_north_deg == 0.0 and cfg.albedo == 0.25 and cfg.cloud_model == "clearsky"


def test_upstream_clearsky_at_noon_equals_pvlib():
    """Upstream: clear-sky GHI > 500 W/m², 0 < zenith < 90, equal to pvlib's Location.get_clearsky (places=4)."""
    sky = solar.irradiance(np.array([UPSTREAM_TIME]), SolarConfig(**UPSTREAM_SITE))
    assert sky["ghi"][0] > 500.0 and 0.0 < sky["solar_zenith"][0] < 90.0
    loc = pvlib.location.Location(37.4, -122.1, "US/Pacific")
    index = pd.DatetimeIndex([pd.Timestamp("2023-07-01 12:00", tz="US/Pacific")])
    want, sun = loc.get_clearsky(index), loc.get_solarposition(index)
    for key in ("ghi", "dni", "dhi"):
        assert sky[key][0] == pytest.approx(want[key].iloc[0], abs=1e-4)
    assert sky["solar_zenith"][0] == pytest.approx(sun["apparent_zenith"].iloc[0], abs=1e-4)
    assert sky["solar_azimuth"][0] == pytest.approx(sun["azimuth"].iloc[0], abs=1e-4)


def test_upstream_clearsky_closure_within_10_w():
    """Upstream: GHI ≈ DNI·cos(zenith) + DHI within 10 W/m²."""
    sky = solar.irradiance(np.array([UPSTREAM_TIME]), SolarConfig(**UPSTREAM_SITE))
    closure = sky["dni"][0] * math.cos(math.radians(sky["solar_zenith"][0])) + sky["dhi"][0]
    assert abs(sky["ghi"][0] - closure) < 10.0


def test_upstream_linear_cloud_cover_30_scales_ghi_by_0_76():
    t = np.array([UPSTREAM_TIME])
    clear = solar.irradiance(t, SolarConfig(**UPSTREAM_SITE))
    cloudy = solar.irradiance(t, SolarConfig(**UPSTREAM_SITE, cloud_model="linear", cloud_cover_pct=30.0))
    assert cloudy["ghi"][0] / clear["ghi"][0] == pytest.approx(0.76, abs=1e-12)
    # DNI by pvlib's DISC (true zenith), DHI the closure remainder
    loc = pvlib.location.Location(37.4, -122.1, "US/Pacific")
    index = pd.DatetimeIndex([pd.Timestamp("2023-07-01 12:00", tz="US/Pacific")])
    zenith = loc.get_solarposition(index)["zenith"]
    disc = pvlib.irradiance.disc(pd.Series(cloudy["ghi"], index), zenith, index)["dni"].iloc[0]
    assert cloudy["dni"][0] == pytest.approx(disc, abs=1e-4)
    dhi = cloudy["ghi"][0] - disc * math.cos(math.radians(zenith.iloc[0]))
    assert cloudy["dhi"][0] == pytest.approx(max(0.0, dhi), abs=1e-4)


def test_upstream_poa_case_equals_pvlib_and_the_isotropic_formula():
    """Upstream: GHI 800, DNI 700, DHI 100, tilt 30, azimuth 180, sun at zenith 30 azimuth 180."""
    poa = float(solar.plane_irradiance(800.0, 700.0, 100.0, 30.0, 180.0, 30.0, 180.0, 0.25))
    want = pvlib.irradiance.get_total_irradiance(30, 180, 30, 180, 700, 800, 100)["poa_global"]
    cos30 = math.cos(math.radians(30.0))
    by_hand = 700.0 * 1.0 + 100.0 * (1 + cos30) / 2 + 800.0 * 0.25 * (1 - cos30) / 2  # AOI = 0
    assert 0.0 < poa < 1500.0
    assert poa == pytest.approx(float(want), abs=1e-4) and poa == pytest.approx(by_hand, abs=1e-9)
    assert poa == pytest.approx(806.6987298, abs=1e-6)


# --------------------------------------------------------------------------------------- physical checks


def _day(start: float, hours: int = 24) -> np.ndarray:
    return start + 3600.0 * np.arange(hours)


@pytest.mark.parametrize("model", ["clearsky", "linear"])
def test_zero_at_night(model):
    cfg = SolarConfig(cloud_model=model, cloud_cover_pct=40.0)
    night = _epoch(2023, 7, 1, 7, 0) + 3600.0 * np.arange(5)  # 00:00 to 04:00 PDT
    sky = solar.irradiance(night, cfg)
    assert np.all(sky["solar_zenith"] > 90.0)
    for key in ("ghi", "dni", "dhi"):
        assert np.all(sky[key] == 0.0), key
    assert np.all(solar.facade_irradiance(night, cfg) == 0.0)
    assert np.all(solar.solar_gains_w(night, np.ones((3, 4)), cfg) == 0.0)


def test_south_facade_gets_more_than_north_on_a_clear_winter_noon():
    poa = solar.facade_irradiance(np.array([WINTER_NOON]), SolarConfig())[0]
    top_north, bottom_south = poa[0], poa[2]
    sky = solar.irradiance(np.array([WINTER_NOON]), SolarConfig())
    # the sun is behind the north façade: it sees only the sky's and the ground's diffuse light
    assert top_north == pytest.approx(sky["dhi"][0] / 2 + 0.25 * sky["ghi"][0] / 2, rel=1e-9)
    assert bottom_south > 5.0 * top_north and bottom_south > 600.0


@pytest.mark.parametrize("model", ["clearsky", "linear"])
def test_facade_poa_never_exceeds_ghi_plus_dni(model):
    t = np.concatenate([_day(_epoch(2023, 7, 1, 7)), _day(_epoch(2023, 12, 21, 8))])
    cover = None if model == "clearsky" else np.linspace(0.0, 100.0, len(t))
    cfg = SolarConfig(cloud_model=model)
    poa = solar.facade_irradiance(t, cfg, cover)
    sky = solar.irradiance(t, cfg, cover)
    assert poa.shape == (len(t), 4) and np.all(np.isfinite(poa)) and np.all(poa >= 0.0)
    assert np.all(poa <= (sky["ghi"] + sky["dni"])[:, None] + 1e-9)
    assert poa.max() > 100.0  # daylight hours are in the sample


def test_a_quarter_turn_of_the_plan_shifts_the_facade_columns():
    t = _day(_epoch(2023, 9, 23, 7))
    base = solar.facade_irradiance(t, SolarConfig(plan_north_deg=0.0))
    turned = solar.facade_irradiance(t, SolarConfig(plan_north_deg=90.0))
    # plan "up" faces East: top sees what the right façade saw, right what the bottom saw, ...
    np.testing.assert_allclose(turned, np.roll(base, -1, axis=1), atol=1e-9)
    np.testing.assert_allclose(solar.facade_irradiance(t, SolarConfig(plan_north_deg=360.0)), base, atol=1e-9)
    assert not np.allclose(turned, base)
    np.testing.assert_allclose(solar.facade_azimuths_deg(SolarConfig(plan_north_deg=300.0)), [300, 30, 120, 210])


def test_solar_gains_sum_poa_times_area_times_shgc():
    t = _day(_epoch(2023, 8, 1, 7))
    cfg = SolarConfig(window_shgc=0.4)
    windows = np.array([[2.0, 0.0, 1.0, 0.0], [0.0, 3.0, 0.0, 0.5], [0.0, 0.0, 0.0, 0.0]])
    gains = solar.solar_gains_w(t, windows, cfg)
    poa = solar.facade_irradiance(t, cfg)
    assert gains.shape == (len(t), 3)
    np.testing.assert_allclose(gains[:, 0], 0.4 * (2.0 * poa[:, 0] + 1.0 * poa[:, 2]), rtol=1e-12)
    np.testing.assert_allclose(gains[:, 1], 0.4 * (3.0 * poa[:, 1] + 0.5 * poa[:, 3]), rtol=1e-12)
    assert np.all(gains[:, 2] == 0.0) and gains[:, 0].max() > 0.0
    with pytest.raises(ValueError, match=r"\(zones, 4\)"):
        solar.solar_gains_w(t, np.ones((3, 3)), cfg)


def test_a_cloud_cover_series_drives_the_linear_model_and_is_refused_by_clearsky():
    t = np.full(3, UPSTREAM_TIME)
    cfg = SolarConfig(cloud_model="linear", cloud_cover_pct=50.0)
    sky = solar.irradiance(t, cfg, np.array([0.0, 50.0, 100.0]))
    np.testing.assert_allclose(sky["ghi"] / sky["ghi"][0], [1.0, 0.6, 0.2], rtol=1e-12)
    assert solar.irradiance(t[:1], cfg)["ghi"][0] == pytest.approx(sky["ghi"][1], rel=1e-12)  # static 50 %
    with pytest.raises(ValueError, match="clearsky"):
        solar.irradiance(t, SolarConfig(), np.zeros(3))
    with pytest.raises(ValueError, match="120"):
        solar.irradiance(t, cfg, np.array([0.0, 120.0, 0.0]))
    with pytest.raises(ValueError, match=r"shape \(3,\)"):
        solar.irradiance(t, cfg, np.zeros(2))


# ------------------------------------------------------------------------------------------- validation


@pytest.mark.parametrize(
    ("field", "value", "match"),
    [
        ("plan_north_deg", -1.0, r"plan_north_deg must be in \[0, 360\].*-1\.0"),
        ("plan_north_deg", 360.5, r"plan_north_deg.*360\.5"),
        ("plan_north_deg", float("nan"), r"plan_north_deg must be a finite number, got nan"),
        ("window_to_wall_ratio", 1.2, r"window_to_wall_ratio must be in \[0, 1\], got 1\.2"),
        ("window_to_wall_ratio", -0.1, r"window_to_wall_ratio.*-0\.1"),
        ("window_shgc", 0.0, r"window_shgc must be in \(0, 1\], got 0\.0"),
        ("window_shgc", 1.5, r"window_shgc.*1\.5"),
        ("cloud_cover_pct", -5.0, r"cloud_cover_pct must be in \[0, 100\] %, got -5\.0"),
        ("cloud_cover_pct", 101.0, r"cloud_cover_pct.*101\.0"),
        ("cloud_model", "campbell_norman", r"cloud_model must be one of .*'campbell_norman'"),
        ("albedo", 2.0, r"albedo must be in \[0, 1\], got 2\.0"),
        ("latitude_deg", 91.0, r"latitude_deg.*91\.0"),
        ("longitude_deg", -181.0, r"longitude_deg.*-181\.0"),
        ("altitude_m", float("inf"), r"altitude_m must be a finite number"),
        ("time_zone", "Mars/Olympus", r"time_zone 'Mars/Olympus' is not a known IANA time zone"),
        ("window_shgc", True, r"window_shgc must be a finite number, got True"),
    ],
)
def test_config_rejects_bad_values_naming_them(field, value, match):
    with pytest.raises(ValueError, match=match) as info:
        SolarConfig(**{field: value})
    assert "\n" not in str(info.value)


def test_config_accepts_the_interval_ends():
    SolarConfig(plan_north_deg=0.0, window_to_wall_ratio=0.0, window_shgc=1.0, cloud_cover_pct=0.0)
    SolarConfig(plan_north_deg=360.0, window_to_wall_ratio=1.0, cloud_cover_pct=100.0, altitude_m=-10.0)


# ---------------------------------------------------------------------------------------------- windows


def test_windows_of_a_single_room_exactly():
    plan = np.full((7, 8), 2, np.int8)
    plan[1:6, 1:7] = 1  # a one-cell wall ring around ...
    plan[2:5, 2:6] = 0  # ... a 3-row x 4-column room
    fp = preprocess_plan(plan, cell_size_m=0.5)
    windows = solar.facade_windows(fp, floor_height_m=3.0, wwr=0.4)
    face = 0.5 * 3.0 * 0.4
    np.testing.assert_allclose(windows, [[4 * face, 3 * face, 4 * face, 3 * face]], rtol=1e-12)
    # the six top faces: two corners (no zone) and the four over the room
    rows, cols, zone = solar.exposed_faces(fp)["top"]
    assert rows.tolist() == [1] * 6 and cols.tolist() == list(range(1, 7)) and zone.tolist() == [-1, 0, 0, 0, 0, -1]


def test_windows_behind_a_thick_wall_need_the_walk_to_reach_it():
    plan = np.full((9, 10), 2, np.int8)
    plan[1:8, 1:9] = 1  # a two-cell wall ring
    plan[3:6, 3:7] = 0
    fp = preprocess_plan(plan, cell_size_m=0.5)
    assert np.all(solar.facade_windows(fp, 3.0, 0.4, max_wall_cells=1) == 0.0)
    np.testing.assert_allclose(solar.facade_windows(fp, 3.0, 0.4, max_wall_cells=2), [[2.4, 1.8, 2.4, 1.8]])


def test_the_walk_starts_on_the_face_and_stops_at_exterior_space():
    plan = np.full((8, 10), 2, np.int8)
    plan[1:7, 1:9] = 1
    plan[3, 3:7] = 2  # a light well under a two-cell roof wall, open to the room below it
    plan[4, 3:7] = 0  # a one-row room: its top faces are its own air, on the light well
    fp = preprocess_plan(plan, cell_size_m=0.5)
    windows = solar.facade_windows(fp, 3.0, 0.4)
    # top: the four air faces on the light well (the outer roof faces see exterior space behind two wall cells);
    # bottom: through the two-cell floor wall; left and right: through two wall cells in the room's row
    np.testing.assert_allclose(windows, 0.6 * np.array([[4, 1, 4, 1]]), rtol=1e-12)
    rows, _, zone = solar.exposed_faces(fp)["top"]
    assert zone[rows == 1].tolist() == [-1] * 8 and zone[rows == 4].tolist() == [0] * 4


def test_windows_of_two_rooms_behind_one_ring(small_plan):
    fp = preprocess_plan(small_plan, cell_size_m=0.1)
    windows = solar.facade_windows(fp, floor_height_m=3.0, wwr=0.5)
    face = 0.1 * 3.0 * 0.5
    # left room 10 x 10 cells, right room 10 rows x 11 columns; the wall between them meets the ring at
    # the top and the bottom, where the faces belong to no room
    np.testing.assert_allclose(windows, face * np.array([[10, 0, 10, 10], [11, 10, 11, 0]]), rtol=1e-12)
    assert (solar.exposed_faces(fp)["top"][2] < 0).sum() == 3  # two corners and the wall stub


def test_windows_of_a_generated_sb1_plan():
    fp = preprocess_plan(generate_sb1_plan(seed=0, scale=0.15), cell_size_m=0.1)
    height, wwr = 3.0, 0.33
    face = fp.cell_size_m * height * wwr
    windows = solar.facade_windows(fp, height, wwr)
    faces = solar.exposed_faces(fp)
    assert windows.shape == (fp.n_zones, 4) and np.all(windows >= 0.0)
    exposed = [fp.exposed_top, fp.exposed_right, fp.exposed_bottom, fp.exposed_left]
    for k, facade in enumerate(solar.FACADES):
        unattributed = int((faces[facade][2] < 0).sum())
        assert windows[:, k].sum() == pytest.approx(wwr * height * fp.cell_size_m * (exposed[k].sum() - unattributed))
        # the outer wall is one cell thick: each attributed face has its zone's air right behind it
        di, dj = {"top": (1, 0), "right": (0, -1), "bottom": (-1, 0), "left": (0, 1)}[facade]
        behind = np.roll(fp.zone_id, (-di, -dj), axis=(0, 1))[exposed[k]]
        want = face * np.bincount(behind[behind >= 0], minlength=fp.n_zones)
        np.testing.assert_allclose(windows[:, k], want, rtol=1e-12)
    # per floor, the 15 walls between the 16 north (south) perimeter offices and the two corners have no room
    # behind them; on the east and west façades, the corners and the walls on either side of both corridors
    assert [int((faces[f][2] < 0).sum()) for f in solar.FACADES] == [34, 8, 34, 8]
    assert [int((windows[:, k] > 0).sum()) for k in range(4)] == [32, 6, 32, 6]


# ------------------------------------------------------------------------------------------ cloud cover


def _write_weather(path, rows):
    frame = pd.DataFrame(rows, columns=["Time", "TempF", "SkyCoverage"])
    frame.to_csv(path)
    return path


def test_cloud_cover_reader_drops_missing_values_and_interpolates(tmp_path):
    path = _write_weather(
        tmp_path / "w.csv",
        [
            ("20230701-0000", 60.0, 0),
            ("20230701-0100", 60.0, -9999),
            ("20230701-0200", 61.0, 50),
            ("20230701-0300", 61.0, 25),
        ],
    )
    times, cover = solar.cloud_cover_from_csv(path)
    t0 = _epoch(2023, 7, 1, 0)
    np.testing.assert_array_equal(times, t0 + 3600.0 * np.array([0, 2, 3]))
    np.testing.assert_array_equal(cover, [0.0, 50.0, 25.0])
    at = solar.cloud_cover_at(t0 + np.array([0.0, 3600.0, 9000.0, 10800.0]), times, cover)
    np.testing.assert_allclose(at, [0.0, 25.0, 37.5, 25.0])
    with pytest.raises(WeatherError, match=r"falls in a 2\.0 h gap"):
        solar.cloud_cover_at(np.array([t0 + 3600.0]), times, cover, max_gap_s=3600.0)


def test_cloud_cover_outside_the_file_is_a_clear_error(tmp_path):
    path = _write_weather(tmp_path / "w.csv", [("20230701-0000", 60.0, 0), ("20230701-0100", 60.0, 25)])
    times, cover = solar.cloud_cover_from_csv(path)
    late = _epoch(2023, 7, 1, 1, 5)
    with pytest.raises(WeatherError) as info:
        solar.cloud_cover_at(np.array([_epoch(2023, 7, 1, 0, 30), late]), times, cover, source=str(path))
    message = str(info.value)
    assert message.startswith("irradiance data do not cover the run: 2023-07-01T01:05:00+00:00 is outside")
    assert "2023-07-01T00:00:00+00:00 to 2023-07-01T01:00:00+00:00" in message and str(path) in message


def test_cloud_cover_reader_errors(tmp_path):
    no_column = tmp_path / "no.csv"
    pd.DataFrame({"Time": ["20230701-0000"], "TempF": [60.0]}).to_csv(no_column)
    with pytest.raises(WeatherError, match=r"lacks column\(s\) \['SkyCoverage'\]"):
        solar.cloud_cover_from_csv(no_column)
    bad = _write_weather(tmp_path / "bad.csv", [("20230701-0000", 60.0, 0), ("20230701-0100", 60.0, 150)])
    with pytest.raises(WeatherError, match=r"SkyCoverage 150 in data row 1"):
        solar.cloud_cover_from_csv(bad)
    with pytest.raises(WeatherError, match="does not exist"):
        solar.cloud_cover_from_csv(tmp_path / "absent.csv")


def test_the_public_weather_file_has_sky_cover(weather_csv):
    times, cover = solar.cloud_cover_from_csv(weather_csv)
    raw = pd.read_csv(weather_csv)
    assert len(times) == int((raw["SkyCoverage"] != -9999).sum()) and len(times) < len(raw)
    assert set(np.unique(cover)) <= {0.0, 25.0, 50.0} and np.all(np.diff(times) > 0)
    day = SB1_START_UTC + 300.0 * np.arange(288)  # the SB1 scenarios' first day, 5-min steps
    at = solar.cloud_cover_at(day, times, cover, source=str(weather_csv))
    assert at.shape == (288,) and np.all((at >= 0.0) & (at <= 50.0))
    gains = solar.solar_gains_w(day, np.ones((2, 4)), SolarConfig(cloud_model="linear"), at)
    assert gains.shape == (288, 2) and gains.max() > 0.0
    with pytest.raises(WeatherError, match="irradiance data do not cover the run: 2024-01-01"):
        solar.cloud_cover_at(np.array([_epoch(2024, 1, 1)]), times, cover, source=str(weather_csv))


# ------------------------------------------------------------------------ the weather's sky cover in the gains


def _sun_of_a_day(weather, cfg, start, n_steps=24, dt=300.0):
    from sbdata.sim.config import OccupancyConfig, ScheduleConfig
    from sbdata.sim.inputs.exogenous import exogenous
    from sbdata.sim.physics import Physics

    windows = np.array([[0.0, 2.0, 3.0, 1.0], [4.0, 0.0, 0.0, 0.0]])
    exo = exogenous(np.array([start]), n_steps, dt, weather, ScheduleConfig(), OccupancyConfig(), 2, Physics(), [1],
                    None, None, (cfg, windows))  # fmt: skip
    return exo.gains_w[0], start + dt * np.arange(n_steps) + dt / 2, windows


def test_a_replay_files_sky_cover_drives_the_solar_gains_at_each_step(tmp_path):
    from sbdata.sim.inputs.weather import ReplayWeather

    rows = [
        (f"20230701-{h:02d}00", 60.0, c) for h, c in zip(range(16, 24), (0, 25, -9999, 50, 100, 75, 0, 25), strict=True)
    ]
    weather = ReplayWeather.from_csv(_write_weather(tmp_path / "w.csv", rows))
    times, cover = weather.sky_cover
    assert len(times) == 7 and cover.tolist() == [0.0, 25.0, 50.0, 100.0, 75.0, 0.0, 25.0]
    start = _epoch(2023, 7, 1, 17, 0)  # 10:00 PDT, two hours of 5-min steps
    gains, mid, windows = _sun_of_a_day(weather, SolarConfig(), start)
    at = solar.cloud_cover_at(mid, times, cover)
    assert at.min() < at.max()  # the cover changes within the run
    expected = solar.solar_gains_w(mid, windows, SolarConfig(cloud_model="linear"), at)
    np.testing.assert_allclose(gains, expected, rtol=1e-12)
    clear, _, _ = _sun_of_a_day(weather, SolarConfig(weather_sky_cover=False), start)
    np.testing.assert_allclose(clear, solar.solar_gains_w(mid, windows, SolarConfig()), rtol=1e-12)
    # clouds dim the sunny façades; DISC's split of the cloudy sky gives the north façade more diffuse light
    assert gains[:, 0].sum() < clear[:, 0].sum() and gains[:, 1].sum() > clear[:, 1].sum()
    # weather without a sky cover (a file without the column, the sinusoid) keeps the configured clear sky
    plain = ReplayWeather.from_csv(_write_weather(tmp_path / "p.csv", [(t, f, 0) for t, f, _ in rows]))
    bare = ReplayWeather(plain.times, plain.temps_k, plain.source)
    np.testing.assert_allclose(_sun_of_a_day(bare, SolarConfig(), start)[0], clear, rtol=1e-12)


def test_a_run_the_sky_cover_does_not_cover_is_one_line_naming_its_span(tmp_path):
    from sbdata.sim.inputs.weather import ReplayWeather

    rows = [(f"20230701-{h:02d}00", 60.0, -9999 if h > 18 else 25) for h in range(16, 24)]
    weather = ReplayWeather.from_csv(_write_weather(tmp_path / "w.csv", rows))
    with pytest.raises(WeatherError) as info:
        _sun_of_a_day(weather, SolarConfig(), _epoch(2023, 7, 1, 18, 0))  # runs to 20:00 UTC
    message = str(info.value)
    assert "\n" not in message and message.startswith("irradiance data do not cover the run: 2023-07-01T18:02:30")
    assert "covers 2023-07-01T16:00:00+00:00 to 2023-07-01T18:00:00+00:00" in message
    empty = ReplayWeather.from_csv(_write_weather(tmp_path / "e.csv", [(t, f, -9999) for t, f, _ in rows]))
    with pytest.raises(WeatherError, match="has 0 valid SkyCoverage values"):
        _sun_of_a_day(empty, SolarConfig(), _epoch(2023, 7, 1, 17, 0))
    with pytest.raises(ValueError, match="weather_sky_cover must be True or False, got 1"):
        SolarConfig(weather_sky_cover=1)


def test_the_public_files_sky_cover_reaches_a_realistic_building(weather_csv):
    from sbdata.sim.inputs.weather import ReplayWeather
    from sbdata.sim.profiles import REALISTIC_BUILDING
    from sbdata.sim.simulator import make_building, reset

    weather = ReplayWeather.from_csv(weather_csv)
    for a, b in zip(weather.sky_cover, solar.cloud_cover_from_csv(weather_csv), strict=True):
        np.testing.assert_array_equal(a, b)
    plan = generate_sb1_plan(scale=0.3, cell_size_m=REALISTIC_BUILDING.cell_size_m)
    building = make_building(plan, weather, physics="realistic")
    state = reset(building, SB1_START_UTC, n_steps=288)
    mid = state.exo.t[0, :-1] + 150.0
    cover = solar.cloud_cover_at(mid, *weather.sky_cover)
    sun = solar.solar_gains_w(mid, building.windows, SolarConfig(cloud_model="linear"), cover)
    no_sun = dataclasses.replace(building, physics=building.physics.replace(solar_gains=False))
    gains = state.exo.gains_w[0] - reset(no_sun, SB1_START_UTC, n_steps=288).exo.gains_w[0]
    np.testing.assert_allclose(gains, sun, rtol=1e-9, atol=1e-9)
    # the file's sky cover spans its temperatures; one cut short stops the reset of a day past it
    times, cover = weather.sky_cover
    short = dataclasses.replace(building, weather=dataclasses.replace(weather, sky_cover=(times[:48], cover[:48])))
    with pytest.raises(
        WeatherError, match=r"do not cover the run: .* covers 2023-06-30T17:00:00\+00:00 to 2023-07-02T16"
    ):
        reset(short, SB1_START_UTC, n_steps=288)


def test_the_runner_refuses_a_run_past_the_sky_cover_before_it_starts(tmp_path):
    from sbdata.simulate import SimulationConfig, build

    plan = tmp_path / "plan.npy"
    np.save(plan, generate_sb1_plan(scale=0.3, cell_size_m=0.2))
    rows = [(f"20230706-{h:02d}00", 60.0, 25 if h < 9 else -9999) for h in range(24)]
    csv = str(_write_weather(tmp_path / "w.csv", rows))
    config = SimulationConfig(plan_path=str(plan), weather_csv=csv, start="2023-07-05T23:00", steps=36)
    with pytest.raises(WeatherError) as info:
        build(dataclasses.replace(config, physics="realistic"))
    message = str(info.value)
    assert "\n" not in message and message.startswith("the sky cover does not cover the simulated period")
    assert "which covers 2023-07-06T00:00:00+00:00 to 2023-07-06T08:00:00+00:00" in message
    build(config)  # the sbsim profile has no solar gains: its run is covered by the temperatures
