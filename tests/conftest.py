"""Shared fixtures: the reference data in ../shared (skipped with a reason when it is absent)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

SHARED = Path(__file__).resolve().parents[2] / "shared"
REFERENCE = SHARED / "reference" / "sbsim"
WEATHER_DIR = SHARED / "data"
WEATHER_CSV = WEATHER_DIR / "local_weather_moffett_field_20230701_20231122.csv"
SB1_START_UTC = 1688626800.0  # 2023-07-06 07:00 UTC = 00:00 PDT, Thursday


@pytest.fixture(scope="session")
def reference_dir() -> Path:
    if not (REFERENCE / "R1_summer_min_action.npz").exists():
        pytest.skip(f"sbsim reference runs not found at {REFERENCE} (../shared is absent on a user's machine)")
    return REFERENCE


@pytest.fixture(scope="session")
def weather_csv() -> Path:
    if not WEATHER_CSV.exists():
        pytest.skip(f"public weather file not found at {WEATHER_CSV} (../shared is absent on a user's machine)")
    return WEATHER_CSV


@pytest.fixture()
def small_plan() -> np.ndarray:
    """Two 8x10 rooms side by side behind one wall ring, inside exterior space."""
    plan = np.full((14, 26), 2, np.int8)
    plan[1:13, 1:25] = 1
    plan[2:12, 2:12] = 0
    plan[2:12, 13:24] = 0
    return plan
