"""Shared fixtures. Engine tests are marked `engine(name)`; CI installs every engine so they run there."""

from __future__ import annotations

import os

import pytest


@pytest.fixture(autouse=True)
def _isolated_cache(tmp_path_factory, monkeypatch):
    # Generated specimens go to a per-session cache, never the user's ~/.cache
    monkeypatch.setenv("DEMCROSS_CACHE", str(tmp_path_factory.getbasetemp() / "cache"))


def engine_available(name: str) -> bool:
    from demcross.adapters import get_adapter

    try:
        adapter = get_adapter(name)
    except Exception:
        return False
    return adapter.probe(adapter.default_profile()).found


def pytest_collection_modifyitems(config, items):
    # In CI every engine must be there: its tests run and fail if it is missing, never skip.
    if os.environ.get("CI") == "true":
        return
    for item in items:
        marker = item.get_closest_marker("engine")
        if marker and not engine_available(marker.args[0]):
            item.add_marker(pytest.mark.skip(reason=f"engine {marker.args[0]} not installed"))
