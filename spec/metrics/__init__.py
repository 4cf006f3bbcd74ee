"""Clause result formulas of ISO 18646-2 clauses 5–10, one module per clause.

``common`` (Metric, intervals), ``geometry`` and ``trajectory`` (shared measures), then
``pose`` (5), ``detection`` (6), ``avoidance`` (7), ``path`` (8), ``passage`` (9),
``mapping`` (10). See docs/metrics.md.
"""
