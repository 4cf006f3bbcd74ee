"""Fixtures shared by the test modules (helpers that are plain functions live in fakes.py)."""

from __future__ import annotations

import sys
from collections.abc import Iterator
from pathlib import Path

import pytest
from fakes import free_endpoint
from pgserver import pg_database  # noqa: F401  (a fixture)

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:  # "--backend tests.fakes:FakeBackend" from any working directory
    sys.path.insert(0, str(ROOT))


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """Under ``pytest -n N --dist loadgroup`` a module runs on one worker (its module-scoped
    fixtures are made once), unless it names a group of its own (``xdist_group``)."""
    for item in items:
        if item.get_closest_marker("xdist_group") is None:
            item.add_marker(pytest.mark.xdist_group(item.module.__name__))


@pytest.fixture(scope="module")
def router() -> Iterator[str]:
    """A Python Zenoh session in router mode on a free 127.0.0.1 port (no scouting)."""
    pytest.importorskip("zenoh")
    from isoplan.backends.zenoh.link import LinkSettings, open_session

    endpoint = free_endpoint()
    session = open_session(LinkSettings(connect=(), listen=(endpoint,), mode="router"))
    yield endpoint
    session.close()
