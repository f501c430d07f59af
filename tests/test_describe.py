"""A config schema in words, read from the models' JSON schema."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, PositiveFloat

from redqp.config.describe import Schema, field_default, root_node, schema_markdown, schema_rows, show


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid")


class _A(_Strict):
    type: Literal["a"]
    size: int = Field(2, ge=1, le=9, description="how big")


class _B(_Strict):
    type: Literal["b"]


class _Sample(_Strict):
    gain: PositiveFloat | list[PositiveFloat] = Field(1.0, description="a gain [1/s]")
    mode: Literal["x", "y"] | None = None
    file: Path | None = None
    pair: tuple[float, float] = (0.5, 1.5)
    table: dict[str, Any] = Field({})
    shape: Annotated[_A | _B, Field(discriminator="type")]
    items: list[_B] = Field([])


def _field(name: str) -> Any:
    return Schema(_Sample).node(root_node(_Sample)["properties"][name])


def test_describe_words_for_each_kind_of_node() -> None:
    schema = Schema(_Sample)
    assert schema.describe(_field("gain")) == "a number > 0 or a list of numbers > 0"
    assert schema.describe(_field("mode")) == "x, y or null"
    assert schema.describe(_field("file")) == "a file path or null"
    assert schema.describe(_field("pair")) == "a list of 2 numbers"
    assert schema.describe(_field("table")) == "a mapping of names to any values"
    assert schema.describe(_field("shape")) == "a mapping with type: a, b"
    assert schema.describe(_field("items")) == "a list of mappings with keys type"
    assert schema.describe(Schema(_A).node(root_node(_A)["properties"]["size"])) == "an integer >= 1 and <= 9"


def test_rows_expand_tagged_unions_and_lists_of_mappings() -> None:
    assert schema_rows(_Sample) == [
        ("gain", "a number > 0 or a list of numbers > 0", "1.0", "a gain [1/s]"),
        ("mode", "x, y or null", "null", ""),
        ("file", "a file path or null", "null", ""),
        ("pair", "a list of 2 numbers", "[0.5, 1.5]", ""),
        ("table", "a mapping of names to any values", "{}", ""),
        ("shape", "a mapping with type: a, b", "required", ""),
        ("shape.size (a)", "an integer >= 1 and <= 9", "2", "how big"),
        ("items", "a list of mappings with keys type", "[]", ""),
        ("items[].type", "b", "required", ""),
    ]
    assert (
        schema_markdown(_Sample).splitlines()[2]
        == "| `gain` | a number > 0 or a list of numbers > 0 | `1.0` | a gain [1/s] |"
    )


def test_field_defaults_are_json_data() -> None:
    assert field_default(["outer", "method"]) == "pseudoinverse"
    assert field_default(["robot", "params", "lengths"]) == [0.3134, 0.3134, 0.3134]
    assert field_default(["plant", "sensor"]) == {
        "resolution_deg": 0.0,
        "position_noise_deg": 0.0,
        "velocity_noise_deg": 0.0,
        "delay_steps": 0,
    }
    assert field_default(["outer", "limits"]) == []
    assert field_default(["trajectory", "radius"]) is None  # required: no default
    assert field_default(["outer", "nosuch"]) is None


def test_show_renders_values_as_yaml_would() -> None:
    assert [show(v) for v in (True, None, float("inf"), float("nan"), "a", [1, 2.5])] == [
        "true",
        "null",
        ".inf",
        ".nan",
        "'a'",
        "[1, 2.5]",
    ]
    assert show({"a\nb": 1}) == "{'a\\nb': 1}"
    assert show("x" * 50) == repr("x" * 50)[:37] + "..."
