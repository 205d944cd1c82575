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


@pytest.fixture(autouse=True, scope="session")
def sb3_logdir(tmp_path_factory):
    """SB3's learn() makes a log folder, by default /tmp/SB3-<time>, and leaves it: one in pytest's tmp instead."""
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("SB3_LOGDIR", str(tmp_path_factory.mktemp("sb3")))
        yield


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


TINY = {"plan_scale": 0.15, "calibrated": False}
"""Env keywords of a tiny uncalibrated SB1 (126 zones, about 1/44 of the floor area) for fast tests."""


@pytest.fixture(scope="session")
def tiny_env(tmp_path_factory) -> dict:
    """Env keywords of the tiny SB1, with a zone network fitted for it in a private cache.

    The fit records 48 grid steps of the four fitting policies (a few seconds), so the zone fidelity
    of the tiny plan exists without shipping one.
    """
    import os

    from sbdata.fit_zone import fit_policies
    from sbdata.scenarios import build, get_scenario
    from sbdata.sim.zone_fit import fit, record

    cache = tmp_path_factory.mktemp("sbdata-cache")
    old = os.environ.get("SBDATA_CACHE")
    os.environ["SBDATA_CACHE"] = str(cache)
    sc = get_scenario("sb1-summer", **TINY)
    grid = build(sc, fidelity="grid")
    data = record(grid, sc.start_utc + 5 * 3600, 294.0, fit_policies(), 48)
    (cache / "zone").mkdir()
    fit(grid, data).save(cache / "zone" / f"{sc.plan_key()}.npz")
    yield dict(TINY)
    if old is None:
        os.environ.pop("SBDATA_CACHE", None)
    else:
        os.environ["SBDATA_CACHE"] = old


@pytest.fixture(scope="session")
def tiny_datasets(tiny_env, tmp_path_factory):
    """Tiny schedule and min-action datasets (3 episodes each) in a private catalogue and Minari root."""
    import os

    import sbdata.datasets as sd

    from .test_datasets import write_recipe

    catalogue, root = tmp_path_factory.mktemp("catalogue"), tmp_path_factory.mktemp("minari")
    old = {k: os.environ.get(k) for k in ("SBDATA_CATALOGUE", "MINARI_DATASETS_PATH")}
    os.environ["SBDATA_CATALOGUE"], os.environ["MINARI_DATASETS_PATH"] = str(catalogue), str(root)
    for policy in ("schedule", "min-action"):
        write_recipe(catalogue, f"sbdata/sb1-summer/{policy}-v1", policy=policy)
        sd.generate(sd.get_recipe(f"sbdata/sb1-summer/{policy}-v1"))
    yield
    for k, v in old.items():
        if v is None:
            os.environ.pop(k, None)
        else:
            os.environ[k] = v


@pytest.fixture()
def real_catalogue(monkeypatch):
    """The repository's catalogue (another fixture may have pointed SBDATA_CATALOGUE at a tiny one)."""
    from sbdata.datasets.recipes import SHIPPED_CATALOGUE

    monkeypatch.setenv("SBDATA_CATALOGUE", str(SHIPPED_CATALOGUE))
