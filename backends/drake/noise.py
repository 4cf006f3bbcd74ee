"""Deterministic noise streams: chunks of standard normals drawn from seeded generators.

Each stream is consumed in a fixed order by the model's discrete updates, so a trial's
noise is a pure function of its seed (never drawn inside an output calculation: those are
cached and re-evaluated lazily, see the shared tech notes).
"""

from __future__ import annotations

import numpy as np


class NormalStream:
    """Rows of ``width`` standard normals, handed out one row at a time as Python floats."""

    def __init__(self, rng: np.random.Generator, width: int, chunk: int = 2048) -> None:
        self._rng = rng
        self._width = width
        self._chunk = chunk
        self._rows: list[list[float]] = []
        self._i = 0

    def row(self) -> list[float]:
        if self._i >= len(self._rows):
            self._rows = self._rng.standard_normal((self._chunk, self._width)).tolist()
            self._i = 0
        r = self._rows[self._i]
        self._i += 1
        return r

    def array(self, n: int) -> np.ndarray:
        """``n`` standard normals at once (for scans), from the same generator."""
        return self._rng.standard_normal(n)


def streams(seed: int, names: tuple[str, ...]) -> dict[str, np.random.Generator]:
    """One independent generator per name, all derived from ``seed``."""
    root = np.random.SeedSequence(int(seed) & 0xFFFFFFFFFFFFFFFF)
    return {
        name: np.random.Generator(np.random.PCG64(s))
        for name, s in zip(names, root.spawn(len(names)), strict=True)
    }
