"""isoplan: test plans and a runner for the navigation tests of ISO 18646-2:2024.

The namespace has three parts, mapped from the top-level folders of the repository:
``isoplan.spec`` (what the standard and the plan say; pure), ``isoplan.runner``
(orchestration, store, CLI) and ``isoplan.backends`` (the only code that touches a world).
"""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("isoplan")
except PackageNotFoundError:  # running from a source tree that was not installed
    __version__ = "0+unknown"
