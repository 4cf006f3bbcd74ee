"""Backend discovery (entry points, module:Class) and the capability check before a run."""

from __future__ import annotations

from importlib.metadata import EntryPoint

import pytest
from fakes import FakeBackend, PoseOnlyBackend, make_trial
from isoplan.backends import registry
from isoplan.backends.registry import check_capabilities, installed_backends, load_backend
from isoplan.spec.errors import BackendUnavailable, MissingCapability


def _eps(monkeypatch, **targets: str | list[str]) -> None:
    eps = {
        name: [EntryPoint(name, t, registry.GROUP) for t in ([v] if isinstance(v, str) else v)]
        for name, v in targets.items()
    }
    monkeypatch.setattr(registry, "_entry_points", lambda: eps)


def test_load_by_entry_point_name_and_by_module_class(monkeypatch) -> None:
    _eps(monkeypatch, fake="fakes:FakeBackend")
    assert load_backend("fake") is FakeBackend
    assert load_backend("fakes:PoseOnlyBackend") is PoseOnlyBackend
    assert registry.backend_target("fake") == "fakes:FakeBackend"


def test_distinct_errors(monkeypatch) -> None:
    _eps(monkeypatch, fake="fakes:FakeBackend", broken="no_such_module_xyz:B",
         typo="fakes:Missing", wrong="fakes:NotABackend", twice=["fakes:FakeBackend", "fakes:PoseOnlyBackend"])  # fmt: skip
    with pytest.raises(
        BackendUnavailable, match=r"unknown backend 'nope' \(installed: broken, fake"
    ):
        load_backend("nope")
    with pytest.raises(
        BackendUnavailable, match="cannot import backend module 'no_such_module_xyz'"
    ):
        load_backend("broken")
    with pytest.raises(BackendUnavailable, match="has no attribute 'Missing'"):
        load_backend("typo")
    with pytest.raises(BackendUnavailable, match="is not a Backend subclass"):
        load_backend("wrong")
    with pytest.raises(BackendUnavailable, match="registered twice"):
        load_backend("twice")
    with pytest.raises(BackendUnavailable, match="not of the form module:Class"):
        load_backend("fakes:")


def test_installed_backends_report_load_errors_instead_of_raising(monkeypatch) -> None:
    _eps(monkeypatch, fake="fakes:FakeBackend", broken="no_such_module_xyz:B")
    infos = {i.name: i for i in installed_backends()}
    assert infos["fake"].version == "1.0" and infos["fake"].parallel and not infos["fake"].operator
    assert "pose" in infos["fake"].capabilities and infos["fake"].error is None
    assert infos["broken"].error and "no_such_module_xyz" in infos["broken"].error


def test_capability_check_lists_everything_missing() -> None:
    trials = [make_trial(0), make_trial(1, clause="obstacle_avoidance"), make_trial(2, clause="mapping")]  # fmt: skip
    check_capabilities(FakeBackend, trials)
    check_capabilities(PoseOnlyBackend, trials[:1])
    with pytest.raises(MissingCapability) as exc:
        check_capabilities(PoseOnlyBackend, trials)
    assert "lacks: contact, map, mapping, obstacle_avoidance" in str(exc.value)


def test_the_in_tree_entry_points_are_registered() -> None:
    names = set(registry._entry_points())
    assert {"drake", "zenoh", "replay"} <= names
