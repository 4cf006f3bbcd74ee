"""isoplan: test plans and a runner for the navigation tests of ISO 18646-2:2024.

The namespace has three parts, mapped from the top-level folders of the repository:
``isoplan.spec`` (what the standard and the plan say; pure), ``isoplan.runner``
(orchestration, store, CLI) and ``isoplan.backends`` (the only code that touches a world).
"""

from typing import Any


def __getattr__(name: str) -> Any:
    """``__version__``, read from the installed metadata on first use (looking it up costs
    ``isoplan validate`` a scan of the installed distributions)."""
    if name != "__version__":
        raise AttributeError(f"module 'isoplan' has no attribute {name!r}")
    from importlib.metadata import PackageNotFoundError, version

    try:
        value = version("isoplan")
    except PackageNotFoundError:  # running from a source tree that was not installed
        value = "0+unknown"
    globals()["__version__"] = value
    return value
