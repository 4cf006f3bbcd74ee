"""Fuzzing: 10,000 plans mutated from plans/ through ``validate`` and ``compile`` (issue 17).

Run: python benchmarks/fuzz.py [COUNT] [SEED]
Each plan is one of plans/ (includes resolved from a copy of the folder) mutated by a
seeded mutator: on the YAML tree (type changes, unit swaps, deletions, duplications, deep
nesting, huge and non-finite numbers) or on the text (non-UTF-8 bytes, YAML tags, anchors
and alias bombs, duplicate keys, truncation, byte flips). Every plan goes through
``isoplan validate`` (the CLI's main, output captured) and the compiler (``load_document`` +
``stream_document`` + the first trials as JSON, what ``isoplan compile --json`` does). A failure
is any exception other than the project's errors, or a rejection without a located
message (``file:line[:column]``). Prints the count checked, the rejections and every failure.
"""

from __future__ import annotations

import contextlib
import io
import itertools
import json
import random
import re
import shutil
import sys
import tempfile
import time
import traceback
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

ROOT = Path(__file__).resolve().parents[1]
UNITS = ["m", "mm", "cm", "km", "deg", "rad", "s", "ms", "min", "kg", "g", "m/s", "mm/s", "km/h", "lx", "%", "degC", "K", "N", "furlong", "m/s^2", "", "µm", "°"]  # fmt: skip
STRANGE = [None, True, False, 0, -1, 1e308, -1e308, 10**40, float("nan"), float("inf"), "", "x" * 300, [], {}, [[[]]], "1e999 m", "-0 mm", "0x10 m", "NaN m", "inf deg", "12 m m", "∞", "\u202e", 3.5, "3,5 m", {"a": None}]  # fmt: skip
TEXT_SNIPPETS = [
    "!!python/object/apply:os.system ['true']",
    "!!binary aGVsbG8=",
    "!include nothing.yaml",
    "!!timestamp 2001-12-14",
    "!!set {a, b}",
    "&x [*x]",
    "*nowhere",
    "? [complex, key]\n: v",
    "<<: *missing",
    "\t\ttab: indented",
    "%YAML 1.1\n---",
    "--- second document",
    "key: [unclosed",
    '"\\uD800"',
]


@dataclass(frozen=True)
class Failure:
    """A plan that crashed or was rejected without a location."""

    index: int
    seed_plan: str
    mutation: str
    step: str
    detail: str


def seed_plans() -> list[Path]:
    """Every plan of plans/ (the valid ones, the lab template and the invalid examples)."""
    return sorted(p for p in (ROOT / "plans").rglob("*.yaml") if "robots" not in p.parts and "labs" not in p.parts)  # fmt: skip


def _paths(root: Any, budget: int = 5000) -> list[tuple[Any, ...]]:
    """Paths of the tree's nodes, breadth first, at most ``budget`` (aliases are shared
    nodes: an alias bomb would otherwise expand)."""
    out: list[tuple[Any, ...]] = []
    queue: list[tuple[tuple[Any, ...], Any]] = [((), root)]
    while queue and len(out) < budget:
        path, node = queue.pop(0)
        out.append(path)
        if isinstance(node, dict):
            queue += [((*path, k), v) for k, v in node.items()]
        elif isinstance(node, list):
            queue += [((*path, i), v) for i, v in enumerate(node)]
    return out


def _get(node: Any, path: tuple[Any, ...]) -> Any:
    for p in path:
        node = node[p]
    return node


def _set(root: Any, path: tuple[Any, ...], value: Any) -> Any:
    if not path:
        return value
    _get(root, path[:-1])[path[-1]] = value
    return root


def _swap_unit(value: Any, rng: random.Random) -> Any:
    if isinstance(value, str) and re.match(r"^\s*[-+0-9.eE]+\s*\S+", value):
        number = (
            value.split()[0]
            if " " in value.strip()
            else re.match(r"[-+0-9.eE]+", value.strip()).group(0)
        )  # type: ignore[union-attr]
        return f"{number} {rng.choice(UNITS)}".strip()
    if isinstance(value, int | float) and not isinstance(value, bool):
        return f"{value} {rng.choice(UNITS)}"
    return f"{rng.uniform(-1e3, 1e3):g} {rng.choice(UNITS)}"


def mutate_tree(data: Any, rng: random.Random) -> tuple[Any, str]:
    """One structural mutation of the YAML tree; returns (tree, what was done)."""
    paths = _paths(data)
    path = rng.choice(paths)
    target = _get(data, path)
    kind = rng.choice(["type", "unit", "delete", "duplicate", "nest", "huge", "strange", "rename", "number"])  # fmt: skip
    where = ".".join(map(str, path)) or "<root>"
    if kind == "type":
        value: Any = rng.choice([str(target), [target], {"value": target}, 42, None, True])
    elif kind == "unit":
        value = _swap_unit(target, rng)
    elif kind == "delete" and path:
        parent = _get(data, path[:-1])
        del parent[path[-1]]
        return data, f"delete {where}"
    elif kind == "duplicate" and path and isinstance(_get(data, path[:-1]), list):
        parent = _get(data, path[:-1])
        parent.insert(path[-1], json.loads(json.dumps(target, default=str)))
        return data, f"duplicate {where}"
    elif kind == "nest":
        value = target
        for _ in range(rng.choice([5, 50, 500])):
            value = [value] if rng.random() < 0.5 else {"n": value}
    elif kind == "huge":
        value = rng.choice([10**rng.randrange(6, 400), -(10 ** rng.randrange(6, 40)), 1e308, 2**63, 100_000, 100_001, 2_000_001])  # fmt: skip
    elif kind == "rename" and path and isinstance(_get(data, path[:-1]), dict):
        parent = _get(data, path[:-1])
        parent[f"{path[-1]}_{rng.choice(['x', 'typo', ''])}"] = parent.pop(path[-1])
        return data, f"rename {where}"
    elif kind == "number" and isinstance(target, str):
        value = re.sub(r"[-+]?\d+(\.\d+)?", lambda m: rng.choice(["0", "-1", "1e9", "nan", "1e-300", "00"]), target)  # fmt: skip
    else:
        value = rng.choice(STRANGE)
    return _set(data, path, value), f"{kind} {where}"


def mutate_text(text: bytes, rng: random.Random) -> tuple[bytes, str]:
    """One textual mutation of the file's bytes."""
    lines = text.split(b"\n")
    i = rng.randrange(len(lines))
    kinds = ["bytes", "tag", "anchor", "dupkey", "truncate", "flip", "bom", "indent"]
    kind = "bomb" if rng.random() < 0.04 else rng.choice(kinds)  # a bomb costs ~1 s to refuse
    if kind == "bytes":
        junk = bytes(rng.choice([0xFF, 0xFE, 0xC3, 0x80, 0x00, 0xED, 0xA0, 0x1B]) for _ in range(rng.randrange(1, 6)))  # fmt: skip
        pos = rng.randrange(len(lines[i]) + 1)
        lines[i] = lines[i][:pos] + junk + lines[i][pos:]
    elif kind == "tag":
        if b":" in lines[i]:
            k, _, v = lines[i].partition(b":")
            lines[i] = k + b": " + rng.choice(TEXT_SNIPPETS).encode() + b" " + v.strip()
        else:
            lines.insert(i, rng.choice(TEXT_SNIPPETS).encode())
    elif kind == "anchor":
        if b":" in lines[i] and not lines[i].rstrip().endswith(b":"):
            k, _, v = lines[i].partition(b":")
            lines[i] = k + b": &anc " + v.strip()
            lines.append(b"extra_alias: *anc")
    elif kind == "bomb":
        depth = rng.randrange(3, 12)
        bomb = [b"z0: &z0 [lol, lol, lol, lol, lol, lol, lol, lol, lol, lol]"]
        for d in range(1, depth):
            bomb.append(f"z{d}: &z{d} [{', '.join([f'*z{d - 1}'] * 10)}]".encode())
        lines += bomb
    elif kind == "dupkey":
        lines.insert(i, lines[i])
    elif kind == "truncate":
        return text[: rng.randrange(len(text) + 1)], "truncate"
    elif kind == "flip":
        b = bytearray(text)
        for _ in range(rng.randrange(1, 4)):
            if b:
                b[rng.randrange(len(b))] = rng.randrange(256)
        return bytes(b), "flip bytes"
    elif kind == "bom":
        return rng.choice([b"\xef\xbb\xbf", b"\xff\xfe", b"\xfe\xff"]) + text, "bom"
    elif kind == "indent":
        lines[i] = b" " * rng.randrange(1, 7) + lines[i]
    return b"\n".join(lines), f"{kind} line {i + 1}"


def mutate(path: Path, rng: random.Random) -> tuple[bytes, str]:
    """1-3 mutations of one seed plan, structural or textual."""
    text = path.read_bytes()
    done = []
    for _ in range(rng.randrange(1, 4)):
        if rng.random() < 0.5:
            try:
                data = yaml.safe_load(text)
            except Exception:  # noqa: BLE001 - PyYAML itself crashes on some inputs (e.g. a bad !!timestamp)
                data = None
            if isinstance(data, dict | list) and data and b"&" not in text:  # no alias trees
                data, what = mutate_tree(data, rng)
                try:
                    text = yaml.safe_dump(data, sort_keys=False, allow_unicode=True).encode()
                except (yaml.YAMLError, RecursionError, ValueError):
                    text, what = mutate_text(text, rng)
                done.append(what)
                continue
        text, what = mutate_text(text, rng)
        done.append(what)
    return text, "; ".join(done)


LOCATED = re.compile(r"^(?P<file>\S[^:]*\.ya?ml):\d+(:\d+)?: ")


def _located(message: str, name: str) -> bool:
    """Every line of an error starts with a YAML file and a line (``file:line[:column]: ``):
    the plan itself (``name``) or a file it includes."""
    lines = [x.removeprefix("error: ") for x in message.strip().splitlines() if x.strip()]
    return (
        bool(lines)
        and all(LOCATED.match(x) for x in lines)
        and any(name in x or "include" in x or ".yaml" in x for x in lines)
    )


def check(plan: Path) -> tuple[str, str] | bool:
    """(step, detail) of a failure of ``plan`` through validate and compile, else whether
    validate rejected it (exit 2, with a located message)."""
    from isoplan.runner.cli import main
    from isoplan.spec.compiler import stream_document
    from isoplan.spec.errors import IsoplanError
    from isoplan.spec.source import load_document

    out, err = io.StringIO(), io.StringIO()
    try:
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            code = main(["validate", "-q", str(plan)])
    except BaseException:  # noqa: BLE001 - a crash is exactly what is looked for
        return "validate", traceback.format_exc()
    if code == 2 and not _located(err.getvalue(), plan.name):
        return "validate", f"exit 2 without a located message:\n{err.getvalue()}"
    if code not in (0, 1, 2):
        return "validate", f"exit {code}:\n{err.getvalue()}"
    try:
        stream = stream_document(load_document(plan))  # what isoplan compile does
        for t in itertools.islice(stream, 200):
            json.dumps(t.to_json(), allow_nan=False)
    except IsoplanError as exc:
        if not _located(str(exc), plan.name):
            return "compile", f"{type(exc).__name__} without a located message:\n{exc}"
    except BaseException:  # noqa: BLE001
        return "compile", traceback.format_exc()
    return code == 2


def run(count: int, seed: int, out: Any = None) -> tuple[int, list[Failure]]:
    """Check ``count`` mutated plans; returns (rejected, failures)."""
    rng = random.Random(seed)
    seeds = seed_plans()
    failures: list[Failure] = []
    rejected = 0
    with tempfile.TemporaryDirectory(prefix="isoplan-fuzz-") as tmp:
        plans = Path(tmp) / "plans"
        shutil.copytree(ROOT / "plans", plans)
        for index in range(count):
            source = rng.choice(seeds)
            text, what = mutate(source, rng)
            target = plans / source.relative_to(ROOT / "plans").parent / f"fuzz-{index}.yaml"
            target.write_bytes(text)
            found = check(target)
            if isinstance(found, bool):
                rejected += found
            else:
                failures.append(Failure(index, source.name, what, *found))
                if out is not None:
                    print(f"FAIL #{index} {source.name} [{what}] in {found[0]}:\n{found[1]}", file=out)  # fmt: skip
            target.unlink()
    return rejected, failures


def main(argv: list[str]) -> int:
    count = int(argv[0]) if argv else 10_000
    seed = int(argv[1]) if len(argv) > 1 else 18646
    t0 = time.perf_counter()
    rejected, failures = run(count, seed, sys.stdout)
    elapsed = time.perf_counter() - t0
    print(f"fuzz: {count} mutated plans (seed {seed}) through validate and compile in {elapsed:.1f} s: "
          f"{rejected} rejected with a located message, {count - rejected - len(failures)} accepted, "
          f"{len(failures)} failures (tracebacks or unlocated rejections)")  # fmt: skip
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
