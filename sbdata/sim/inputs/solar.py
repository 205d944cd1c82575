"""Solar heat gains through the windows of a floor plan's façades, from pvlib (issue 38, realistic profile).

Pure functions over arrays, SI units (W, m², degrees), times as epoch seconds UTC:

- `SolarConfig`: the site, the plan's orientation, the glazing and the cloud model;
- `facade_windows`: window area (m²) of each zone on each plan façade, from the plan's geometry;
- `irradiance`: global, direct-normal and diffuse horizontal irradiance and the sun's position;
- `facade_irradiance`: plane-of-array irradiance on the four vertical plan façades;
- `solar_gains_w`: the heat (W) the sun puts into each zone through its windows;
- `cloud_cover_from_csv` (`sbdata.sim.inputs.weather`'s) / `cloud_cover_at`: the sky cover of an sbsim-format
  weather file, on step times (`ReplayWeather.sky_cover` holds it; `sbdata.sim.inputs.exogenous` feeds it to
  the gains when `SolarConfig.weather_sky_cover`).

Upstream sbsim's model (google/sbsim `smart_control/simulator/solar_radiation.py`): Mountain View site,
pvlib clear sky (Ineichen, Linke turbidity from pvlib's table) or its 'linear' cloud model
GHI = GHI_clear·(1 − 0.8·cc/100), DNI from pvlib's DISC decomposition, DHI = max(0, GHI − DNI·cos z); façades
vertical, top/right/bottom/left of the plan facing N/E/S/W when the plan is not rotated; plane-of-array
irradiance by pvlib's isotropic sky with albedo 0.25. Upstream stops at the irradiance (it has a window
transmittance constant but no window heat balance); the gain through a window here is POA × area × SHGC.

Façade columns everywhere are the plan directions in `FACADES` order: top (row 0 side), right, bottom, left.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache
from numbers import Integral, Real
from typing import Protocol
from zoneinfo import ZoneInfo, ZoneInfoNotFoundError

import numpy as np
import pandas as pd
import pvlib

from sbdata.sim.errors import WeatherError
from sbdata.sim.inputs.clock import iso_utc
from sbdata.sim.inputs.weather import MISSING_SKY_COVER, cloud_cover_from_csv  # noqa: F401 - this module's API

FACADES = ("top", "right", "bottom", "left")
PLAN_AZIMUTH_DEG = (0.0, 90.0, 180.0, 270.0)  # of each plan façade's outward normal when plan "up" is North
FACADE_TILT_DEG = 90.0
CLOUD_MODELS = ("clearsky", "linear")
LINEAR_CLOUD_FACTOR = 0.8  # upstream: GHI = GHI_clear * (1 - 0.8 * cc / 100)

# (row step, column step) from a CV with an exposed face towards the inside of the building, per façade.
_INWARD = {"top": (1, 0), "right": (0, -1), "bottom": (-1, 0), "left": (0, 1)}


class PlanGeometry(Protocol):
    """What `facade_windows` reads of a plan: `sbdata.sim.plan.floorplan.FloorPlan` has it (this module may not
    import the `plan` sub-package, so it names the attributes instead)."""

    exterior_wall: np.ndarray
    interior_wall: np.ndarray
    zone_id: np.ndarray
    exposed_top: np.ndarray
    exposed_right: np.ndarray
    exposed_bottom: np.ndarray
    exposed_left: np.ndarray
    cell_size_m: float


def _number(name: str, value: object) -> float:
    if isinstance(value, bool) or not isinstance(value, Real) or not math.isfinite(float(value)):
        raise ValueError(f"{name} must be a finite number, got {value!r}")
    return float(value)


@dataclass(frozen=True)
class SolarConfig:
    """Where the building is, how its plan is turned, what its windows let in, and how cloudy the sky is.

    `plan_north_deg` is the compass azimuth (degrees clockwise from North) that the plan's "up" (row 0 side)
    faces, in [0, 360]: 0 is upstream's orientation (top façade faces North), 90 turns the top façade East.

    `window_to_wall_ratio` is the glazed fraction of each exterior wall face. The default 0.33 is the DOE
    medium-office prototype's (ASHRAE 90.1-2019 model: 33.0% on every façade, plenum walls counted).

    `window_shgc` is the window's solar heat gain coefficient: the fraction of the solar irradiance incident on
    the window that ends up as heat in the zone (transmitted plus the absorbed part that flows inwards). It is
    applied to the whole plane-of-array irradiance, with no incidence-angle modifier and no shading. The default
    0.25 is the ASHRAE 90.1-2019 climate-zone-3 (Mountain View is 3C) window of the DOE medium-office prototype
    (U 0.42 Btu/h·ft²·°F, SHGC 0.25: openstudio-standards' 90.1-2019 construction properties, "Weighted
    MediumOffice" exterior window), a low-e double glazing. Upstream sbsim's 0.8 is the solar transmittance of
    clear single glass and would overstate an office's gains about threefold.

    `cloud_model` 'clearsky' uses pvlib's Ineichen clear sky and takes no cloud cover; 'linear' scales the clear
    sky GHI by (1 − 0.8·cc/100) with cc the cloud cover in % (the static `cloud_cover_pct`, unless a series is
    passed to the functions) and splits it with DISC. Unlike upstream, 'linear' with 0 % is not the clear sky:
    its DNI/DHI split comes from DISC.

    `weather_sky_cover` True: when the building's weather carries a sky cover (`ReplayWeather.sky_cover`, a
    replay file's `SkyCoverage` column), the 'linear' model runs on it, interpolated to each step, in place of
    `cloud_model` and `cloud_cover_pct` (`sbdata.sim.inputs.exogenous`); weather without one keeps them.

    `altitude_m` None lets pvlib look the site's altitude up (about −2 m at the default site).
    """

    latitude_deg: float = 37.4263
    longitude_deg: float = -122.0349
    altitude_m: float | None = None
    time_zone: str = "US/Pacific"
    plan_north_deg: float = 0.0
    window_to_wall_ratio: float = 0.33
    window_shgc: float = 0.25
    albedo: float = 0.25
    cloud_model: str = "clearsky"
    cloud_cover_pct: float = 0.0
    weather_sky_cover: bool = True

    def __post_init__(self) -> None:
        lat = _number("latitude_deg", self.latitude_deg)
        if not -90.0 <= lat <= 90.0:
            raise ValueError(f"latitude_deg must be in [-90, 90], got {self.latitude_deg!r}")
        lon = _number("longitude_deg", self.longitude_deg)
        if not -180.0 <= lon <= 180.0:
            raise ValueError(f"longitude_deg must be in [-180, 180], got {self.longitude_deg!r}")
        if self.altitude_m is not None:
            _number("altitude_m", self.altitude_m)
        if not isinstance(self.time_zone, str):
            raise ValueError(f"time_zone must be an IANA time-zone name, got {self.time_zone!r}")
        try:
            ZoneInfo(self.time_zone)
        except (ZoneInfoNotFoundError, ValueError) as exc:
            raise ValueError(f"time_zone {self.time_zone!r} is not a known IANA time zone") from exc
        north = _number("plan_north_deg", self.plan_north_deg)
        if not 0.0 <= north <= 360.0:
            raise ValueError(f"plan_north_deg must be in [0, 360] degrees, got {self.plan_north_deg!r}")
        wwr = _number("window_to_wall_ratio", self.window_to_wall_ratio)
        if not 0.0 <= wwr <= 1.0:
            raise ValueError(f"window_to_wall_ratio must be in [0, 1], got {self.window_to_wall_ratio!r}")
        shgc = _number("window_shgc", self.window_shgc)
        if not 0.0 < shgc <= 1.0:
            raise ValueError(f"window_shgc must be in (0, 1], got {self.window_shgc!r}")
        albedo = _number("albedo", self.albedo)
        if not 0.0 <= albedo <= 1.0:
            raise ValueError(f"albedo must be in [0, 1], got {self.albedo!r}")
        if self.cloud_model not in CLOUD_MODELS:
            raise ValueError(f"cloud_model must be one of {CLOUD_MODELS}, got {self.cloud_model!r}")
        cover = _number("cloud_cover_pct", self.cloud_cover_pct)
        if not 0.0 <= cover <= 100.0:
            raise ValueError(f"cloud_cover_pct must be in [0, 100] %, got {self.cloud_cover_pct!r}")
        if not isinstance(self.weather_sky_cover, bool):
            raise ValueError(f"weather_sky_cover must be True or False, got {self.weather_sky_cover!r}")


def facade_azimuths_deg(cfg: SolarConfig) -> np.ndarray:
    """(4,) compass azimuths (degrees clockwise from North) of the outward normals of the plan's top, right,
    bottom and left façades."""
    return np.mod(np.asarray(PLAN_AZIMUTH_DEG) + cfg.plan_north_deg, 360.0)


# ------------------------------------------------------------------------------------------------ geometry


def exposed_faces(fp: PlanGeometry, max_wall_cells: int = 3) -> dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """Every CV face exposed to exterior space, per façade, with the zone whose air lies behind it.

    From a face, the walk goes inwards (perpendicular to the face) from the face's own CV through wall CVs; the
    face belongs to the zone of the first air CV met after at most `max_wall_cells` wall CVs. A face with only
    wall (or exterior space, or the grid's edge) in that reach, such as the outer end of a wall between two
    rooms or a building corner, belongs to no zone (zone -1).

    Returns {façade: (rows, cols, zone)} of the exposed CVs, in row-major order.
    """
    if isinstance(max_wall_cells, bool) or not isinstance(max_wall_cells, Integral) or max_wall_cells < 0:
        raise ValueError(f"max_wall_cells must be a non-negative integer, got {max_wall_cells!r}")
    zone_id = np.asarray(fp.zone_id)
    wall = np.asarray(fp.exterior_wall, bool) | np.asarray(fp.interior_wall, bool)
    h, w = zone_id.shape
    out = {}
    for facade in FACADES:
        rows, cols = np.nonzero(np.asarray(getattr(fp, f"exposed_{facade}"), bool))
        di, dj = _INWARD[facade]
        zone = np.full(rows.shape, -1, np.int64)
        searching = np.ones(rows.shape, bool)
        for step in range(max_wall_cells + 1):
            i, j = rows + step * di, cols + step * dj
            on_grid = (i >= 0) & (i < h) & (j >= 0) & (j < w)
            searching &= on_grid
            ii, jj = np.where(on_grid, i, 0), np.where(on_grid, j, 0)
            found = searching & (zone_id[ii, jj] >= 0)
            zone[found] = zone_id[ii, jj][found]
            searching &= ~found & wall[ii, jj]  # only wall lets the walk go on
        out[facade] = (rows, cols, zone)
    return out


def facade_windows(fp: PlanGeometry, floor_height_m: float, wwr: float, max_wall_cells: int = 3) -> np.ndarray:
    """(Z, 4) window area in m² of each zone on the plan's top, right, bottom and left façades.

    Each exposed face of the exterior shell that `exposed_faces` attributes to a zone carries a window of
    `cell_size_m` × `floor_height_m` × `wwr`; faces attributed to no zone carry none.
    """
    height = _number("floor_height_m", floor_height_m)
    if height <= 0.0:
        raise ValueError(f"floor_height_m must be positive, got {floor_height_m!r}")
    ratio = _number("wwr", wwr)
    if not 0.0 <= ratio <= 1.0:
        raise ValueError(f"wwr must be in [0, 1], got {wwr!r}")
    zone_id = np.asarray(fp.zone_id)
    n_zones = int(zone_id.max()) + 1 if zone_id.size else 0
    face_area = float(fp.cell_size_m) * height * ratio
    windows = np.zeros((n_zones, len(FACADES)))
    for k, (_, _, zone) in enumerate(exposed_faces(fp, max_wall_cells).values()):
        windows[:, k] = face_area * np.bincount(zone[zone >= 0], minlength=n_zones)
    return windows


# ---------------------------------------------------------------------------------------------- irradiance


@lru_cache(maxsize=16)
def _location(cfg: SolarConfig) -> pvlib.location.Location:
    return pvlib.location.Location(cfg.latitude_deg, cfg.longitude_deg, cfg.time_zone, cfg.altitude_m)


def _times(times_utc: np.ndarray) -> np.ndarray:
    t = np.asarray(times_utc, np.float64)
    if t.ndim != 1:
        raise ValueError(f"times_utc must be a 1-D array of epoch seconds, got shape {t.shape}")
    if not np.all(np.isfinite(t)):
        raise ValueError(f"times_utc holds a non-finite value at index {int(np.flatnonzero(~np.isfinite(t))[0])}")
    return t


def _cover(cloud_cover_pct: np.ndarray | None, cfg: SolarConfig, n: int) -> np.ndarray:
    if cfg.cloud_model == "clearsky":
        if cloud_cover_pct is not None:
            raise ValueError("cloud_cover_pct was given but cloud_model is 'clearsky', which takes no cloud cover")
        return np.zeros(n)
    if cloud_cover_pct is None:
        return np.full(n, cfg.cloud_cover_pct)
    cc = np.asarray(cloud_cover_pct, np.float64)
    if cc.shape != (n,):
        raise ValueError(f"cloud_cover_pct must have shape ({n},) like times_utc, got {cc.shape}")
    bad = ~(np.isfinite(cc) & (cc >= 0.0) & (cc <= 100.0))
    if bad.any():
        k = int(np.flatnonzero(bad)[0])
        raise ValueError(f"cloud_cover_pct must be in [0, 100] %, got {cc[k]!r} at index {k}")
    return cc


def irradiance(
    times_utc: np.ndarray, cfg: SolarConfig, cloud_cover_pct: np.ndarray | None = None
) -> dict[str, np.ndarray]:
    """Irradiance at the site at each epoch second: (N,) arrays `ghi`, `dni`, `dhi` (W/m², ≥ 0) and the sun's
    `solar_zenith` (apparent, i.e. with refraction) and `solar_azimuth` (clockwise from North), in degrees.

    `cloud_cover_pct` (N,) in % replaces the static cover of a 'linear' config; a 'clearsky' config takes none.
    pvlib gets the times in `cfg.time_zone`, as upstream localises them; pvlib takes the days of year for the
    Linke turbidity and the extraterrestrial irradiance in UTC, so the zone changes no number.
    """
    t = _times(times_utc)
    cc = _cover(cloud_cover_pct, cfg, len(t))
    if len(t) == 0:
        return {k: np.zeros(0) for k in ("ghi", "dni", "dhi", "solar_zenith", "solar_azimuth")}
    index = pd.DatetimeIndex(pd.to_datetime(t, unit="s", utc=True)).tz_convert(cfg.time_zone)
    loc = _location(cfg)
    sun = loc.get_solarposition(index)
    clear = loc.get_clearsky(index, model="ineichen", solar_position=sun)
    ghi = clear["ghi"].to_numpy(np.float64)
    if cfg.cloud_model == "clearsky":
        dni, dhi = clear["dni"].to_numpy(np.float64), clear["dhi"].to_numpy(np.float64)
    else:
        ghi = ghi * (1.0 - LINEAR_CLOUD_FACTOR * cc / 100.0)
        zenith = sun["zenith"].to_numpy(np.float64)
        dni = np.asarray(pvlib.irradiance.disc(pd.Series(ghi, index), sun["zenith"], index)["dni"], np.float64)
        dhi = ghi - dni * np.cos(np.radians(zenith))
    return {
        "ghi": np.maximum(ghi, 0.0),
        "dni": np.maximum(dni, 0.0),
        "dhi": np.maximum(dhi, 0.0),
        "solar_zenith": sun["apparent_zenith"].to_numpy(np.float64),
        "solar_azimuth": sun["azimuth"].to_numpy(np.float64),
    }


def plane_irradiance(
    ghi: np.ndarray,
    dni: np.ndarray,
    dhi: np.ndarray,
    solar_zenith: np.ndarray,
    solar_azimuth: np.ndarray,
    surface_tilt_deg: float,
    surface_azimuth_deg: float,
    albedo: float = 0.25,
) -> np.ndarray:
    """Global irradiance (W/m², ≥ 0) on a plane of the given tilt and azimuth: pvlib's `get_total_irradiance`
    with the isotropic sky (beam DNI·max(cos AOI, 0) + DHI·(1 + cos tilt)/2 + GHI·albedo·(1 − cos tilt)/2)."""
    poa = pvlib.irradiance.get_total_irradiance(
        surface_tilt_deg,
        surface_azimuth_deg,
        np.asarray(solar_zenith, np.float64),
        np.asarray(solar_azimuth, np.float64),
        np.asarray(dni, np.float64),
        np.asarray(ghi, np.float64),
        np.asarray(dhi, np.float64),
        albedo=albedo,
        model="isotropic",
    )["poa_global"]
    return np.maximum(np.asarray(poa, np.float64), 0.0)


def facade_irradiance(times_utc: np.ndarray, cfg: SolarConfig, cloud_cover_pct: np.ndarray | None = None) -> np.ndarray:
    """(N, 4) plane-of-array global irradiance (W/m²) on the vertical top, right, bottom and left plan façades,
    facing `facade_azimuths_deg(cfg)`."""
    sky = irradiance(times_utc, cfg, cloud_cover_pct)
    out = np.empty((len(sky["ghi"]), len(FACADES)))
    for k, azimuth in enumerate(facade_azimuths_deg(cfg)):
        out[:, k] = plane_irradiance(
            sky["ghi"],
            sky["dni"],
            sky["dhi"],
            sky["solar_zenith"],
            sky["solar_azimuth"],
            FACADE_TILT_DEG,
            float(azimuth),
            cfg.albedo,
        )
    return out


def solar_gains_w(
    times_utc: np.ndarray, windows: np.ndarray, cfg: SolarConfig, cloud_cover_pct: np.ndarray | None = None
) -> np.ndarray:
    """(N, Z) solar heat (W) into each zone: Σ over façades of POA × window area × `cfg.window_shgc`.

    `windows` is (Z, 4) in m², as `facade_windows` gives it.
    """
    area = np.asarray(windows, np.float64)
    if area.ndim != 2 or area.shape[1] != len(FACADES):
        raise ValueError(f"windows must be (zones, 4) window areas in m², got shape {area.shape}")
    if not np.all(np.isfinite(area) & (area >= 0.0)):
        raise ValueError("windows must hold finite, non-negative areas in m²")
    return facade_irradiance(times_utc, cfg, cloud_cover_pct) @ area.T * cfg.window_shgc


# ------------------------------------------------------------------------------------------- cloud cover


def cloud_cover_at(
    times_utc: np.ndarray,
    sample_times: np.ndarray,
    sample_cover: np.ndarray,
    source: str = "",
    max_gap_s: float | None = None,
) -> np.ndarray:
    """Cloud cover (%) at each step time, linearly interpolated between the samples of `cloud_cover_from_csv`.

    Raises `WeatherError` ("irradiance data do not cover the run: ...", naming the first uncovered time and the
    samples' span) for a time outside the samples, or, with `max_gap_s`, inside a longer gap between valid
    samples. None interpolates across any gap (the SB1 file's sky cover misses about a quarter of its hours,
    mostly at night, in gaps up to 32 h).
    """
    t = _times(times_utc)
    st = np.asarray(sample_times, np.float64)
    sc = np.asarray(sample_cover, np.float64)
    where = f" of {source!r}" if source else ""
    lo, hi = float(st[0]), float(st[-1])
    outside = (t < lo) | (t > hi)
    if outside.any():
        raise WeatherError(
            f"irradiance data do not cover the run: {iso_utc(float(t[outside][0]))} is outside the sky cover"
            f"{where}, which covers {iso_utc(lo)} to {iso_utc(hi)}"
        )
    if max_gap_s is not None and len(t):
        idx = np.clip(np.searchsorted(st, t, side="right"), 1, len(st) - 1)
        gap = st[idx] - st[idx - 1]
        in_gap = (gap > max_gap_s) & ~np.isin(t, st)
        if in_gap.any():
            k = int(np.flatnonzero(in_gap)[0])
            raise WeatherError(
                f"irradiance data do not cover the run: {iso_utc(float(t[k]))} falls in a {gap[k] / 3600:.1f} h "
                f"gap of the sky cover{where} ({iso_utc(st[idx[k] - 1])} to {iso_utc(st[idx[k]])}, at most "
                f"{max_gap_s / 3600:.1f} h may be interpolated); the samples cover {iso_utc(lo)} to {iso_utc(hi)}"
            )
    return np.interp(t, st, sc)
