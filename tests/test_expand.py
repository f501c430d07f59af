"""Dotted keys, merging, grid points and ``when`` conditions on plain settings."""

from __future__ import annotations

from typing import Any

from redqp.config.expand import get, grid_points, grid_values, leaves, matches, merge, nest, run_label, value_label


def test_dotted_keys_nest_and_merge_with_nested_ones() -> None:
    assert nest({"outer.alpha": -20, "outer": {"K": 35}, "robot.limits_deg.q2": [-150, 60]}) == {
        "outer": {"alpha": -20, "K": 35},
        "robot": {"limits_deg": {"q2": [-150, 60]}},
    }
    assert nest({"a": {"b.c": 1}}) == {"a": {"b": {"c": 1}}}


def test_merge_lays_mappings_key_by_key_and_replaces_the_rest() -> None:
    base = {"outer": {"method": "qp", "limits": [{"type": "position"}]}, "duration": 20.0}
    over = {"outer": {"limits": [], "alpha": 1.0}, "duration": {"x": 1}}
    assert merge(base, over) == {"outer": {"method": "qp", "limits": [], "alpha": 1.0}, "duration": {"x": 1}}
    assert base["outer"]["limits"] == [{"type": "position"}]  # the inputs are not changed


def test_leaves_and_get_read_key_paths() -> None:
    nested = {"outer": {"alpha": 1, "weights": {}}, "seed": 3}
    assert leaves(nested) == [("outer", "alpha"), ("outer", "weights"), ("seed",)]
    assert get(nested, ["outer", "alpha"]) == (True, 1)
    assert get(nested, ["outer", "alpha", "x"]) == (False, None)
    assert get(nested, ["inner"]) == (False, None)


def test_value_labels_and_grid_values() -> None:
    assert [value_label(v) for v in (-20.0, 1e-3, True, None, [], [1.0, 2], {"a": 1.5})] == [
        "-20",
        "0.001",
        "true",
        "null",
        "none",
        "1,2",
        "a=1.5",
    ]
    assert grid_values([0.0, -20.0]) == [("0", 0.0, "[0]"), ("-20", -20.0, "[1]")]
    assert grid_values({"none": [], "pos": [{"type": "position"}]}) == [
        ("none", [], ".none"),
        ("pos", [{"type": "position"}], ".pos"),
    ]


def test_grid_points_are_the_product_first_key_slowest() -> None:
    grid = [("outer.method", grid_values(["pseudoinverse", "qp"])), ("outer.alpha", grid_values([0.0, -20.0]))]
    points = grid_points(grid)
    assert [tuple(v[0] for _, v in p) for p in points] == [
        ("pseudoinverse", "0"),
        ("pseudoinverse", "-20"),
        ("qp", "0"),
        ("qp", "-20"),
    ]
    assert grid_points([]) == [()]


def test_run_labels_use_the_leaf_unless_two_keys_share_it() -> None:
    assert run_label("outer.method", "qp", ["outer.method"]) == "qp"
    assert run_label("outer.alpha", "-20", ["outer.method", "outer.alpha"]) == "alpha=-20"
    keys = ["plant.torque_limits", "robot.params.torque_limits"]
    assert run_label("plant.torque_limits", "10", keys) == "plant.torque_limits=10"


def test_when_matches_lists_as_any_and_missing_keys_by_default() -> None:
    defaults: dict[str, Any] = {"outer.method": "pseudoinverse", "outer.alpha": 0.0}

    def default(parts: list[str]) -> Any:
        return defaults.get(".".join(parts))

    settings = {"outer": {"method": "qp"}}
    assert matches(settings, {"outer.method": ["qp", "qp_soft"]}, default)
    assert not matches(settings, {"outer.method": "qp_soft"}, default)
    assert matches(settings, {"outer": {"method": "qp", "alpha": 0.0}}, default)
    assert not matches(settings, {"outer.method": "qp", "outer.alpha": -20.0}, default)
    assert matches({}, {"outer.method": "pseudoinverse"}, default)
