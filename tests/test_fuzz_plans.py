"""Fuzzing (issue 17 item 6): 500 plans mutated from plans/ by the seeded mutator of
benchmarks/fuzz.py (type changes, unit swaps, deletions, duplications, deep nesting, huge
numbers, non-UTF-8 bytes, YAML tags, anchors and alias bombs) go through ``validate`` and
the compiler with zero tracebacks, every rejection located (file:line[:column]). The full
10,000 run in ``python benchmarks/fuzz.py``."""

from __future__ import annotations

import random
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
import fuzz  # noqa: E402


def test_the_checker_catches_a_crash_and_an_unlocated_rejection(tmp_path: Path, monkeypatch) -> None:  # fmt: skip
    plan = tmp_path / "p.yaml"
    plan.write_text("isoplan: 1\n")
    assert fuzz.check(plan) is True  # rejected, located: fine
    assert fuzz.check(Path(fuzz.ROOT / "plans" / "full.yaml")) is False  # accepted
    import isoplan.spec.compiler as compiler

    def boom(*a, **k):  # type: ignore[no-untyped-def]
        raise ZeroDivisionError("a bug")

    monkeypatch.setattr(compiler, "plan_from_document", boom)
    step, detail = fuzz.check(plan)  # type: ignore[misc]
    assert step == "compile" and "ZeroDivisionError" in detail
    assert not fuzz._located("error: p.yaml: no line here", "p.yaml")
    assert fuzz._located("error: p.yaml:3:4: tests: bad", "p.yaml")


def test_the_mutator_is_seeded() -> None:
    source = fuzz.seed_plans()[0]
    assert fuzz.mutate(source, random.Random(5)) == fuzz.mutate(source, random.Random(5))


@pytest.mark.parametrize("part", range(2))
def test_500_mutated_plans_give_no_traceback_and_only_located_rejections(part: int) -> None:
    rejected, failures = fuzz.run(250, seed=20_000 + part)
    assert 0 < rejected < 250  # the mutations are both caught and (some) harmless
    assert failures == [], "\n\n".join(f"#{f.index} {f.seed_plan} [{f.mutation}] {f.step}:\n{f.detail}" for f in failures[:5])  # fmt: skip
