"""The benchmark scripts still import: a bench is only run by hand, so a renamed function would
otherwise go unnoticed until someone needs its figures."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

BENCH = sorted((Path(__file__).resolve().parents[1] / "bench").glob("*.py"))


@pytest.mark.parametrize("path", BENCH, ids=[p.stem for p in BENCH])
def test_bench_script_imports(path):
    spec = importlib.util.spec_from_file_location(f"bench_{path.stem}", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)  # top-level imports and definitions only: each runs behind __main__
    assert callable(getattr(module, "main", None)), f"{path.name} has no main()"
