"""Shared fixtures. Engine tests are marked `engine(name)`; CI installs every engine so they run there."""

from __future__ import annotations

import os

import pytest


from demcross.specimen import cache_dir

REAL_CACHE = cache_dir()


@pytest.fixture(autouse=True)
def _isolated_cache(tmp_path_factory, monkeypatch):
    # Generated specimens go to a per-session cache, never the user's ~/.cache; the LIGGGHTS build
    # (minutes to make, keyed by its inputs) is shared with the real cache through a link.
    cache = tmp_path_factory.getbasetemp() / "cache"
    if not cache.exists():
        cache.mkdir()
        (REAL_CACHE / "liggghts").mkdir(parents=True, exist_ok=True)
        (cache / "liggghts").symlink_to(REAL_CACHE / "liggghts")
    monkeypatch.setenv("DEMCROSS_CACHE", str(cache))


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
