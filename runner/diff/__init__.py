"""Statistical comparison of two runs (``isoplan diff``; docs/diff.md).

compare.py decides (comparability, typed rows, marks), stats.py tests the per-trial
samples, render.py formats. RUN may be a run id in the store or a report.json file.
"""

from __future__ import annotations

from isoplan.runner.diff.compare import Diff, DiffRow, diff_reports

__all__ = ["Diff", "DiffRow", "diff_reports"]
