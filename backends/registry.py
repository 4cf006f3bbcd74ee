"""Find, load and check backends (entry-point group ``isoplan.backends``).

A backend is named either by its entry-point name (``drake``, ``zenoh``, ``replay`` or one a
lab ships in its own distribution) or, for a backend that is not registered, by
``module:Class`` (``tests.fakes:FakeBackend``). Loading is lazy: only the module of the
backend asked for is imported. Errors are distinct and one line each:

- unknown name                      -> ``BackendUnavailable`` ("unknown backend ...")
- the module fails to import        -> ``BackendUnavailable`` ("cannot import ...")
- the object is not a Backend class -> ``BackendUnavailable`` ("... is not a Backend ...")
- two distributions claim one name  -> ``BackendUnavailable`` ("... registered twice ...")
- the schedule needs what it lacks  -> ``MissingCapability`` (lists every missing item)
"""

from __future__ import annotations

import importlib
import os
import sys
from collections.abc import Iterable
from dataclasses import dataclass
from importlib.metadata import EntryPoint, entry_points

from isoplan.backends.base import Backend, Capability
from isoplan.spec.errors import BackendUnavailable, MissingCapability
from isoplan.spec.trial import Trial

GROUP = "isoplan.backends"

CLAUSE_OBSERVATIONS: dict[str, frozenset[Capability]] = {
    "pose": frozenset({Capability.GROUND_TRUTH}),
    "obstacle_detection": frozenset({Capability.GROUND_TRUTH}),
    "obstacle_avoidance": frozenset({Capability.GROUND_TRUTH, Capability.CONTACT}),
    "path_deviation": frozenset({Capability.GROUND_TRUTH}),
    "narrow_passage": frozenset({Capability.GROUND_TRUTH, Capability.CONTACT}),
    "mapping": frozenset({Capability.MAP}),
}
"""Observations each clause's results are computed from (ISO 18646-2 clauses 5-10)."""


@dataclass(frozen=True)
class BackendInfo:
    """One installed backend as ``isoplan backends`` lists it; ``error`` when it fails to load."""

    name: str
    target: str
    distribution: str | None
    version: str | None = None
    capabilities: tuple[str, ...] = ()
    parallel: bool = False
    operator: bool = False
    error: str | None = None


def _entry_points() -> dict[str, list[EntryPoint]]:
    found: dict[str, list[EntryPoint]] = {}
    for ep in entry_points(group=GROUP):
        found.setdefault(ep.name, []).append(ep)
    return found


def _unique(name: str, eps: list[EntryPoint]) -> EntryPoint:
    targets = sorted({ep.value for ep in eps})
    if len(targets) > 1:
        raise BackendUnavailable(
            f"backend '{name}' is registered twice in group {GROUP}: {', '.join(targets)}"
        )
    return eps[0]


def _import_target(target: str) -> object:
    module_name, _, attr = target.partition(":")
    if not module_name or not attr:
        raise BackendUnavailable(f"backend target '{target}' is not of the form module:Class")
    try:
        module = importlib.import_module(module_name)
    except Exception as exc:  # any import failure of a third-party module
        raise BackendUnavailable(
            f"cannot import backend module '{module_name}': {type(exc).__name__}: {exc}"
        ) from exc
    obj: object = module
    for part in attr.split("."):
        try:
            obj = getattr(obj, part)
        except AttributeError as exc:
            raise BackendUnavailable(
                f"backend module '{module_name}' has no attribute '{attr}'"
            ) from exc
    return obj


def _check_class(label: str, obj: object) -> type[Backend]:
    if not (isinstance(obj, type) and issubclass(obj, Backend)):
        raise BackendUnavailable(
            f"backend '{label}' is not a Backend subclass (got {type(obj).__name__} {obj!r})"
        )
    missing = [a for a in ("name", "version", "capabilities") if not hasattr(obj, a)]
    if missing:
        raise BackendUnavailable(
            f"backend '{label}' lacks class attribute(s): {', '.join(missing)}"
        )
    if getattr(obj, "__abstractmethods__", None):
        raise BackendUnavailable(
            f"backend '{label}' does not implement: {', '.join(sorted(obj.__abstractmethods__))}"
        )
    return obj


def load_backend(name: str) -> type[Backend]:
    """The Backend class registered as ``name``, or named ``module:Class``.

    Raises:
        BackendUnavailable: unknown name, import failure, or not a Backend class.
    """
    if ":" in name:
        if os.getcwd() not in sys.path:  # like `python -m`: a module:Class may live in cwd
            sys.path.append(os.getcwd())
        return _check_class(name, _import_target(name))
    eps = _entry_points()
    if name not in eps:
        known = ", ".join(sorted(eps)) or "none installed"
        raise BackendUnavailable(
            f"unknown backend '{name}' (installed: {known}; or give module:Class)"
        )
    ep = _unique(name, eps[name])
    return _check_class(name, _import_target(ep.value))


def backend_target(name: str) -> str:
    """The ``module:Class`` a backend name resolves to (what worker processes import)."""
    if ":" in name:
        return name
    eps = _entry_points()
    if name not in eps:
        load_backend(name)  # raises the 'unknown backend' error
    return _unique(name, eps[name]).value


def installed_backends() -> list[BackendInfo]:
    """Every registered backend, loaded to read its version and capabilities.

    A backend that fails to load is listed with its error instead of raising.
    """
    infos: list[BackendInfo] = []
    for name, eps in sorted(_entry_points().items()):
        ep = eps[0]
        dist = ep.dist.name if ep.dist is not None else None
        try:
            cls = load_backend(name)
        except BackendUnavailable as exc:
            infos.append(BackendInfo(name, ep.value, dist, error=str(exc)))
            continue
        infos.append(
            BackendInfo(
                name=name,
                target=ep.value,
                distribution=dist,
                version=str(cls.version),
                capabilities=tuple(sorted(str(c) for c in cls.capabilities)),
                parallel=bool(cls.parallel),
                operator=bool(cls.operator),
            )
        )
    return infos


def required_capabilities(trials: Iterable[Trial]) -> frozenset[Capability]:
    """What a schedule needs from a backend: its clauses and their observations."""
    needed: set[Capability] = set()
    for trial in trials:
        needed.add(Capability(trial.clause))
        needed |= CLAUSE_OBSERVATIONS.get(trial.clause, frozenset())
    return frozenset(needed)


def check_capabilities(backend: type[Backend], trials: Iterable[Trial]) -> None:
    """Refuse a schedule the backend cannot carry out, before any trial starts.

    Raises:
        MissingCapability: listing every missing clause and observation.
    """
    have = {str(c) for c in backend.capabilities}
    missing = sorted(str(c) for c in required_capabilities(trials) if str(c) not in have)
    if missing:
        raise MissingCapability(
            f"backend '{backend.name}' cannot run this plan; it lacks: {', '.join(missing)}"
        )
