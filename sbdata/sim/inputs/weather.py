"""Outdoor temperature: replay of sbsim-format CSV files and sbsim's diurnal sinusoid (spec §4); a replay file's sky
cover (`SkyCoverage`, for the realistic profile's solar gains)."""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass
from datetime import date
from functools import lru_cache
from pathlib import Path

import numpy as np
import pandas as pd

from sbdata.sim.errors import WeatherError
from sbdata.sim.inputs.clock import iso_utc, local_fields

CELSIUS_SUSPECT_MAX_F = 50.0  # a whole file below 10 °C is more often a °C column than a cold record
MISSING_SKY_COVER = -9999.0  # what the sbsim-format weather files write for a missing value


class WeatherUnitWarning(UserWarning):
    """A weather file whose TempF column looks like degrees Celsius."""


@dataclass(frozen=True)
class ReplayWeather:
    """Linear interpolation of an hourly `Time` (YYYYMMDD-HHMM, UTC) / `TempF` series, in K.

    `max_gap_s` is the longest gap between samples that may be interpolated across (sbsim
    interpolates across any gap; the SB1 file's longest is 6 h). `sky_cover` is the file's `SkyCoverage`
    column, its valid samples (times, %), when it has one (`cloud_cover_from_csv`); None otherwise.
    """

    times: np.ndarray  # epoch seconds, increasing
    temps_k: np.ndarray
    source: str = ""
    max_gap_s: float = 6 * 3600.0
    sky_cover: tuple[np.ndarray, np.ndarray] | None = None

    @classmethod
    def from_csv(cls, path: str | Path, max_gap_s: float = 6 * 3600.0) -> ReplayWeather:
        path = Path(path)
        frame, times = _read_csv(
            path, "TempF", "sbsim-format files need 'Time' (YYYYMMDD-HHMM, UTC) and 'TempF' (degrees Fahrenheit)"
        )
        temp_f = pd.to_numeric(frame["TempF"], errors="coerce").to_numpy(np.float64)
        if len(temp_f) < 2:
            raise WeatherError(f"weather file {str(path)!r} has {len(temp_f)} data rows; it needs at least 2")
        if not np.all(np.isfinite(temp_f)):
            row = int(np.flatnonzero(~np.isfinite(temp_f))[0])
            raise WeatherError(f"weather file {str(path)!r}: TempF is not a number in data row {row}")
        order = np.argsort(times, kind="stable")
        times, temp_f = times[order], temp_f[order]
        if np.any(np.diff(times) == 0):
            raise WeatherError(f"weather file {str(path)!r} repeats a timestamp")
        if temp_f.max() < CELSIUS_SUSPECT_MAX_F:
            warnings.warn(
                f"weather file {str(path)!r}: every TempF value is below {CELSIUS_SUSPECT_MAX_F:g} °F "
                f"({temp_f.min():.1f} to {temp_f.max():.1f}, i.e. {(temp_f.min() - 32) / 1.8:.1f} to "
                f"{(temp_f.max() - 32) / 1.8:.1f} °C): if the column holds °C, convert it to °F",
                WeatherUnitWarning,
                stacklevel=2,
            )
        sky = None
        if "SkyCoverage" in frame.columns:
            cover = pd.to_numeric(frame["SkyCoverage"], errors="coerce").to_numpy(np.float64)
            sky = _sky_samples(path, times, cover[order], order)
        return cls(times, (temp_f - 32.0) * 5.0 / 9.0 + 273.15, str(path), max_gap_s, sky)

    def temperature(self, t_utc: np.ndarray) -> np.ndarray:
        """Outdoor temperature (K) at epoch seconds `t_utc`; errors outside the file or across long gaps."""
        t = np.asarray(t_utc, np.float64)
        lo, hi = self.times[0], self.times[-1]
        if np.any(t < lo) or np.any(t > hi):
            bad = float(t[(t < lo) | (t > hi)].flat[0])
            raise WeatherError(
                f"time {iso_utc(bad)} is outside the weather data {self.source!r}, which covers "
                f"{iso_utc(lo)} to {iso_utc(hi)}"
            )
        idx = np.clip(np.searchsorted(self.times, t, side="right"), 1, len(self.times) - 1)
        gap = self.times[idx] - self.times[idx - 1]
        on_sample = np.isin(t, self.times)
        if np.any((gap > self.max_gap_s) & ~on_sample):
            k = int(np.flatnonzero(((gap > self.max_gap_s) & ~on_sample).ravel())[0])
            i = int(idx.ravel()[k])
            raise WeatherError(
                f"time {iso_utc(float(t.ravel()[k]))} falls in a {gap.ravel()[k] / 3600:.1f} h gap of "
                f"{self.source!r} ({iso_utc(self.times[i - 1])} to {iso_utc(self.times[i])}); at most "
                f"{self.max_gap_s / 3600:.1f} h may be interpolated"
            )
        return np.interp(t, self.times, self.temps_k)


def cloud_cover_from_csv(path: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """The sky cover of an sbsim-format weather file: (times_utc, cover_pct), its valid samples in time order.

    Reads `Time` (YYYYMMDD-HHMM, UTC) and `SkyCoverage` (%, 0 clear to 100 overcast); rows whose sky cover is
    missing (the files write -9999, or leave it empty) are dropped.
    """
    path = Path(path)
    frame, times = _read_csv(
        path, "SkyCoverage", "the sky cover needs 'Time' (YYYYMMDD-HHMM, UTC) and 'SkyCoverage' (%)", only=True
    )
    order = np.argsort(times, kind="stable")
    if np.any(np.diff(times[order]) == 0):
        raise WeatherError(f"weather file {str(path)!r} repeats a timestamp")
    cover = pd.to_numeric(frame["SkyCoverage"], errors="coerce").to_numpy(np.float64)
    times, cover = _sky_samples(path, times[order], cover[order], order)
    if len(times) < 2:
        raise WeatherError(f"weather file {str(path)!r} has {len(times)} valid SkyCoverage values; it needs 2")
    return times, cover


def _read_csv(path: Path, column: str, need: str, only: bool = False) -> tuple[pd.DataFrame, np.ndarray]:
    """An sbsim-format file's rows (only `Time` and `column` with `only`) and their `Time` as UTC epoch seconds, in
    file order; a missing file, an unreadable one, a missing column (`need` says what is needed) or a bad `Time` is
    a `WeatherError` naming the file."""
    if not path.is_file():
        raise WeatherError(f"weather file {str(path)!r} does not exist")
    try:
        frame = pd.read_csv(path, usecols=(lambda c: c in ("Time", column)) if only else None)
    except (ValueError, OSError, UnicodeDecodeError) as exc:
        raise WeatherError(f"weather file {str(path)!r} is not a readable CSV file: {exc}") from exc
    missing = {"Time", column} - set(frame.columns)
    if missing:
        raise WeatherError(f"weather file {str(path)!r} lacks column(s) {sorted(missing)}: {need}")
    try:
        stamps = pd.to_datetime(frame["Time"], format="%Y%m%d-%H%M", utc=True)
    except (ValueError, TypeError) as exc:
        raise WeatherError(f"weather file {str(path)!r}: 'Time' must be YYYYMMDD-HHMM: {exc}") from exc
    return frame, ((stamps - pd.Timestamp(0, tz="UTC")) / pd.Timedelta(seconds=1)).to_numpy(np.float64)


def _sky_samples(path: Path, times: np.ndarray, cover: np.ndarray, rows: np.ndarray | None = None) -> tuple:
    """The valid (times, %) of a time-ordered `SkyCoverage` column; values outside [0, 100] % raise, naming the
    data row (`rows`: the data row of each sample, by default the order of the file)."""
    cover = np.asarray(cover, np.float64)
    valid = np.isfinite(cover) & (cover != MISSING_SKY_COVER)
    bad = valid & ((cover < 0.0) | (cover > 100.0))
    if bad.any():
        k = int(np.flatnonzero(bad)[0])
        row = k if rows is None else int(rows[k])
        raise WeatherError(
            f"weather file {str(path)!r}: SkyCoverage {cover[k]:g} in data row {row} is not in [0, 100] %"
        )
    return times[valid], cover[valid]


@dataclass(frozen=True)
class SinusoidWeather:
    """sbsim's diurnal sinusoid: `low_k` at midnight, `high_k` at noon.

    `clock` chooses whose midnight: "local" (in `time_zone`, what a scenario means) or "utc" (what
    sbsim computes when handed naive UTC time, as the reference winter runs had to: its low then
    falls at 16:00 PST). sbsim's day-of-year `special_days` are not modelled.
    """

    low_k: float = 273.0
    high_k: float = 283.0
    clock: str = "local"
    time_zone: str = "US/Pacific"

    def __post_init__(self) -> None:
        if self.clock not in ("local", "utc"):
            raise WeatherError(f"sinusoid clock must be 'local' or 'utc', got {self.clock!r}")
        if not (math.isfinite(self.low_k) and math.isfinite(self.high_k) and self.low_k <= self.high_k):
            raise WeatherError(f"sinusoid needs finite low_k <= high_k, got {self.low_k}, {self.high_k}")

    def temperature(self, t_utc: np.ndarray) -> np.ndarray:
        t = np.asarray(t_utc, np.float64)
        if self.clock == "utc":
            seconds = np.mod(t, 86400.0)
        else:
            seconds = local_fields(t.ravel(), self.time_zone)["seconds"].reshape(t.shape)
        theta = 2.0 * np.pi * seconds / 86400.0 - np.pi / 2.0
        return self.low_k + (self.high_k - self.low_k) * (np.sin(theta) + 1.0) / 2.0


@dataclass(frozen=True)
class DailyWeather:
    """A day-to-day weather model of a climate, so days differ: each local day d has its own low (at
    midnight) and high (at noon), and the temperature follows half cosines between consecutive extremes
    (midnight low_d -> noon high_d -> next midnight low_{d+1}), continuous across days.

    The climate is `low_k`/`high_k` (the mean low and high, K). A day's mean departs from the climate's by
    an AR(1) anomaly (standard deviation `anomaly_sd_k`, day-to-day correlation `persistence`) and its
    swing by an independent draw (standard deviation `swing_sd_k`, at least 1 K). Every draw comes from
    `numpy.random.default_rng(seed)`, one per day counted from `EPOCH`, so a date's weather does not
    depend on which days are simulated.
    """

    low_k: float
    high_k: float
    anomaly_sd_k: float = 2.5
    persistence: float = 0.7
    swing_sd_k: float = 1.5
    seed: int = 0
    time_zone: str = "US/Pacific"

    EPOCH = date(2020, 1, 1).toordinal()  # day 0 of the draws
    DAYS = 4018  # 2020-01-01 to 2030-12-31

    def __post_init__(self) -> None:
        values = (self.low_k, self.high_k, self.anomaly_sd_k, self.persistence, self.swing_sd_k)
        if not all(math.isfinite(v) for v in values) or self.low_k > self.high_k:
            raise WeatherError(f"daily weather needs finite settings and low_k <= high_k, got {values}")
        if not 0.0 <= self.persistence < 1.0 or self.anomaly_sd_k < 0 or self.swing_sd_k < 0:
            raise WeatherError("daily weather needs 0 <= persistence < 1 and standard deviations >= 0")

    def extremes(self) -> tuple[np.ndarray, np.ndarray]:
        """(low, high) of every day from `EPOCH`, K."""
        return _daily_extremes(self)

    def temperature(self, t_utc: np.ndarray) -> np.ndarray:
        t = np.asarray(t_utc, np.float64)
        f = local_fields(t.ravel(), self.time_zone)
        day = f["ordinal"] - self.EPOCH
        if day.min() < 0 or day.max() + 1 >= self.DAYS:
            raise WeatherError(
                f"daily weather covers 2020-01-01 to 2030-12-30; time {iso_utc(float(t.ravel()[0]))} is outside"
            )
        low, high = self.extremes()
        half = f["seconds"] / 43200.0  # 0 at midnight, 1 at noon, 2 at the next midnight
        rising = half < 1.0
        start = np.where(rising, low[day], high[day])
        end = np.where(rising, high[day], low[day + 1])
        phase = np.where(rising, half, half - 1.0)
        value = start + (end - start) * (1.0 - np.cos(np.pi * phase)) / 2.0
        return value.reshape(t.shape)


@lru_cache(maxsize=32)
def _daily_extremes(w: DailyWeather) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(w.seed)
    shocks = rng.standard_normal((w.DAYS, 2))
    anomaly = np.empty(w.DAYS)
    anomaly[0] = w.anomaly_sd_k * shocks[0, 0]
    innovation = w.anomaly_sd_k * math.sqrt(1.0 - w.persistence**2)
    for d in range(1, w.DAYS):
        anomaly[d] = w.persistence * anomaly[d - 1] + innovation * shocks[d, 0]
    mean = 0.5 * (w.low_k + w.high_k) + anomaly
    swing = np.maximum(w.high_k - w.low_k + w.swing_sd_k * shocks[:, 1], 1.0)
    return mean - swing / 2.0, mean + swing / 2.0


Weather = ReplayWeather | SinusoidWeather | DailyWeather
