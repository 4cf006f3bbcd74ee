"""Orchestration: CLI, execution loop, job pool, progress, store, resume, report, diff."""
