"""The JSON Schema (isoplan schema) and docs/plan-language.md stay in sync with the models."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import jsonschema
import pytest
import yaml
from isoplan.runner.commands.schema import (
    DOCUMENTED_ELSEWHERE,
    REFERENCE_BEGIN,
    REFERENCE_END,
    markdown_reference,
    plan_schema,
)
from isoplan.spec.source import load_document
from isoplan.spec.validator import RULES

ROOT = Path(__file__).resolve().parents[1]
PLANS = sorted((ROOT / "plans").glob("*.yaml"))
REGENERATE = "run: isoplan schema -o schema/plan.schema.json"


def _own_part(schema: dict[str, Any]) -> dict[str, Any]:
    """The schema without the sections other modules own (simulator, zenoh)."""
    schema = json.loads(json.dumps(schema))
    foreign = {"simulator", "zenoh"}
    for name in foreign:
        schema["properties"].pop(name)
    defs = schema.pop("$defs")
    keep: dict[str, Any] = {}
    todo = [schema]
    while todo:
        node = todo.pop()
        text = json.dumps(node)
        for name, sub in defs.items():
            if (
                name not in keep
                and name not in DOCUMENTED_ELSEWHERE
                and f'"#/$defs/{name}"' in text
            ):
                keep[name] = sub
                todo.append(sub)
    return {**schema, "$defs": keep}


@pytest.fixture(scope="module")
def validator() -> jsonschema.Draft202012Validator:
    schema = plan_schema()
    jsonschema.Draft202012Validator.check_schema(schema)
    return jsonschema.Draft202012Validator(schema)


def test_committed_schema_is_current() -> None:
    committed = json.loads((ROOT / "schema" / "plan.schema.json").read_text(encoding="utf-8"))
    assert _own_part(committed) == _own_part(plan_schema()), REGENERATE


@pytest.mark.parametrize("plan", PLANS, ids=lambda p: p.name)
def test_shipped_plans_pass_the_schema(
    plan: Path, validator: jsonschema.Draft202012Validator
) -> None:
    assert plan.read_text().startswith(
        "# yaml-language-server: $schema=../schema/plan.schema.json\n"
    )
    raw = yaml.safe_load(plan.read_text())
    assert [e.message for e in validator.iter_errors(raw)] == []
    merged = load_document(plan).data
    assert [e.message for e in validator.iter_errors(merged)] == []


def test_schema_rejects_a_misspelled_key_and_a_bare_number(
    validator: jsonschema.Draft202012Validator,
) -> None:
    data = load_document(ROOT / "plans" / "full.yaml").data
    data["tests"]["pose"]["pathz"] = data["tests"]["pose"].pop("paths")
    errors = list(validator.iter_errors(data))
    assert errors
    data = load_document(ROOT / "plans" / "full.yaml").data
    data["robot"]["widht"] = data["robot"].pop("width")
    assert any("widht" in e.message for e in validator.iter_errors(data))
    data = load_document(ROOT / "plans" / "full.yaml").data
    data["robot"]["width"] = 620
    assert list(validator.iter_errors(data))


def test_every_field_has_a_description() -> None:
    schema = plan_schema()
    missing = [
        f"{model}.{field}"
        for model, sub in [("Plan", schema), *schema["$defs"].items()]
        for field, prop in sub.get("properties", {}).items()
        if not prop.get("description")
    ]
    assert missing == []


def test_docs_reference_is_generated_from_the_models() -> None:
    text = (ROOT / "docs" / "plan-language.md").read_text(encoding="utf-8")
    begin = text.index(REFERENCE_BEGIN) + len(REFERENCE_BEGIN)
    end = text.index(REFERENCE_END)
    assert text[begin:end].strip() == markdown_reference().strip(), (
        "regenerate the reference: isoplan schema --markdown"
    )
    for rule in RULES:
        assert f"`{rule}`" in text
