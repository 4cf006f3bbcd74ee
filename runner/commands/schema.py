"""``isoplan schema``: the JSON Schema of the plan language (and its Markdown reference).

``schema/plan.schema.json`` is a committed copy that the shipped plans point editors at
(``# yaml-language-server: $schema=../schema/plan.schema.json``); the field reference of
docs/plan-language.md is ``isoplan schema --markdown``. Tests keep both in sync.
"""

from __future__ import annotations

import json
from typing import Any

import click
from isoplan.runner.output import write_output

SCHEMA_ID = "https://isoplan.dev/schema/plan.schema.json"
REFERENCE_BEGIN = "<!-- BEGIN GENERATED REFERENCE (isoplan schema --markdown) -->"
REFERENCE_END = "<!-- END GENERATED REFERENCE -->"
DOCUMENTED_ELSEWHERE = {"SimulatorSettings": "docs/simulator.md", "LabProfile": "docs/zenoh.md"}
"""Sections owned by other parts of isoplan: the reference points at their own docs."""


def plan_schema() -> dict[str, Any]:
    """The plan's JSON Schema (draft 2020-12) with every field's description.

    A file with ``extends`` or ``include`` gets its required keys from elsewhere, so the
    top-level ``required`` list applies only to plans without them.
    """
    from isoplan.spec.plan import Plan

    schema = Plan.model_json_schema()
    _drop_pydantic_bounds(schema)
    required = schema.pop("required", [])
    schema["if"] = {"anyOf": [{"required": ["extends"]}, {"required": ["include"]}]}
    schema["then"] = {}
    schema["else"] = {"required": required}
    return {"$schema": "https://json-schema.org/draft/2020-12/schema", "$id": SCHEMA_ID, **schema}


def _drop_pydantic_bounds(node: Any) -> None:
    """Remove the ``ge``/``le``/``gt``/``lt`` keys pydantic copies into quantity schemas.

    They are not JSON Schema keywords (the bound applies to the converted SI value, which a
    string pattern cannot express); the loader enforces them.
    """
    if isinstance(node, dict):
        if "x-unit" in node:
            for key in ("ge", "le", "gt", "lt"):
                node.pop(key, None)
        for value in node.values():
            _drop_pydantic_bounds(value)
    elif isinstance(node, list):
        for value in node:
            _drop_pydantic_bounds(value)


def schema_text() -> str:
    return json.dumps(plan_schema(), indent=2, ensure_ascii=False) + "\n"


def _ref_name(ref: str) -> str:
    return ref.rsplit("/", 1)[-1]


def _type_text(prop: dict[str, Any], refs: list[str]) -> str:
    if "$ref" in prop:
        name = _ref_name(prop["$ref"])
        refs.append(name)
        return f"[{name}](#{name.lower()})"
    if "anyOf" in prop:
        parts = [_type_text(p, refs) for p in prop["anyOf"]]
        return " \\| ".join(p for p in parts if p)
    if "const" in prop:
        return f"`{json.dumps(prop['const'])}`"
    if "enum" in prop:
        return " \\| ".join(f"`{v}`" for v in prop["enum"])
    if "x-unit" in prop:
        lu = ", L_U" if "L_U" in prop.get("pattern", "") else ""
        return f"{prop['x-dimension']} ({prop['x-unit']}{lu})"
    kind = prop.get("type")
    if kind == "array":
        if "prefixItems" in prop:
            return "[" + ", ".join(_type_text(p, refs) for p in prop["prefixItems"]) + "]"
        return f"list of {_type_text(prop.get('items', {}), refs)}"
    if kind == "object":
        value = prop.get("additionalProperties")
        inner = _type_text(value, refs) if isinstance(value, dict) else "any"
        return f"mapping of name to {inner}"
    if kind == "null":
        return "null"
    return str(kind or "any")


def _default_text(prop: dict[str, Any], required: bool) -> str:
    if required:
        return "required"
    if "x-default" in prop:
        return f"`{prop['x-default']}`"
    if "default" in prop:
        value = prop["default"]
        if value is None or value == [] or value == {}:
            return "—"
        return f"`{json.dumps(value)}`"
    return "(section defaults)"


def markdown_reference() -> str:
    """The field reference: one table per model, reached from Plan in breadth-first order."""
    schema = plan_schema()
    defs: dict[str, Any] = schema.get("$defs", {})
    root = {**schema, "required": schema["else"]["required"]}
    lines: list[str] = []
    queue: list[tuple[str, dict[str, Any]]] = [("Plan", root)]
    seen = {"Plan"}
    tail: list[str] = []
    while queue:
        name, model = queue.pop(0)
        lines += [f"### {name}", ""]
        doc = (model.get("description") or "").strip().splitlines()
        if doc:
            lines += [doc[0], ""]
        lines += [
            "| field | type (unit) | default | clause | description |",
            "|---|---|---|---|---|",
        ]
        required = set(model.get("required", []))
        refs: list[str] = []
        for field, prop in model.get("properties", {}).items():
            text = _type_text(prop, refs)
            desc = " ".join((prop.get("description") or "").split())
            flag = " [default]" if prop.get("x-project-default") else ""
            clause = prop.get("x-clause", "")
            lines.append(
                f"| `{field}` | {text} | {_default_text(prop, field in required)}{flag} "
                f"| {clause} | {desc} |"
            )
        lines.append("")
        for ref in refs:
            if ref in DOCUMENTED_ELSEWHERE and ref not in seen:
                seen.add(ref)
                tail += [f"### {ref}", "", f"See {DOCUMENTED_ELSEWHERE[ref]}.", ""]
            elif ref not in seen and ref in defs:
                seen.add(ref)
                queue.append((ref, defs[ref]))
    return "\n".join(lines + tail).rstrip() + "\n"


@click.command(name="schema")
@click.option("--markdown", is_flag=True, help="Print the field reference as Markdown instead.")
@click.option(
    "-o", "--output", type=click.Path(dir_okay=False, writable=True), help="Write to FILE."
)
def command(markdown: bool, output: str | None) -> int:
    """Print the JSON Schema of the plan language (for editors and CI checks)."""
    text = markdown_reference() if markdown else schema_text()
    if output:
        write_output(output, text)
    else:
        click.echo(text, nl=False)
    return 0
