"""Tests of fts_gym.core.io: the one JSON conversion and the atomic JSON writer."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from fts_gym.core.io import atomic_write_json, json_ready


def test_json_ready_converts_numpy_scalars_and_arrays_to_python_types() -> None:
    value = {
        "f": np.float64(0.1),
        "f32": np.float32(0.5),
        "i": np.int64(7),
        "b": np.bool_(True),
        "arr": np.array([[1.0, 2.5], [3.0, 4.0]]),
        "ints": np.arange(3, dtype=np.int32),
        "bools": np.array([True, False]),
        "tuple": (1, np.int8(2)),
        3: "int key",
    }
    out = json_ready(value)
    assert out == {
        "f": 0.1,
        "f32": 0.5,
        "i": 7,
        "b": True,
        "arr": [[1.0, 2.5], [3.0, 4.0]],
        "ints": [0, 1, 2],
        "bools": [True, False],
        "tuple": [1, 2],
        "3": "int key",
    }
    assert type(out["f"]) is float and type(out["f32"]) is float
    assert type(out["i"]) is int and type(out["b"]) is bool
    assert all(type(v) is int for v in out["ints"]) and all(type(v) is bool for v in out["bools"])
    assert type(out["tuple"]) is list


def test_json_ready_keeps_bool_apart_from_int() -> None:
    # bool is a subclass of int: it must stay a bool (JSON true), not become 1.
    assert json_ready([True, np.bool_(False), 1]) == [True, False, 1]
    assert [type(v) for v in json_ready([True, np.bool_(False), 1])] == [bool, bool, int]


def test_json_ready_nonfinite_floats_become_null_or_stay() -> None:
    value = {"nan": math.nan, "inf": np.float64(np.inf), "ninf": -math.inf, "arr": np.array([1.0, np.nan])}
    assert json_ready(value) == {"nan": None, "inf": None, "ninf": None, "arr": [1.0, None]}
    kept = json_ready(value, null_nonfinite=False)
    assert math.isnan(kept["nan"]) and kept["inf"] == math.inf and kept["ninf"] == -math.inf
    assert kept["arr"][0] == 1.0 and math.isnan(kept["arr"][1])
    # Strict JSON text round trip of the null version.
    assert json.loads(json.dumps(json_ready(value), allow_nan=False))["arr"] == [1.0, None]


def test_json_ready_paths_strings_and_none_pass_through() -> None:
    assert json_ready({"p": Path("a") / "b.csv", "s": "x", "n": None}) == {
        "p": "a/b.csv",
        "s": "x",
        "n": None,
    }
    with pytest.raises(TypeError):  # an object JSON cannot write is left for json.dumps to refuse
        json.dumps(json_ready({"o": object()}))


def test_atomic_write_json_modes(tmp_path: Path) -> None:
    value = {"b": np.float64(np.nan), "a": np.array([1, 2])}
    state = atomic_write_json(tmp_path / "state.json", value)  # run state: NaN kept, keys sorted
    text = state.read_text()
    assert text.endswith("\n") and text.index('"a"') < text.index('"b"') and "NaN" in text
    assert math.isnan(json.loads(text)["b"])
    result = atomic_write_json(tmp_path / "r.json", value, sort_keys=False, null_nonfinite=True)
    text = result.read_text()
    assert text.index('"b"') < text.index('"a"') and "NaN" not in text
    assert json.loads(text) == {"b": None, "a": [1, 2]}
    assert not list(tmp_path.glob(".*.tmp"))  # no temporary file left behind


def test_atomic_write_json_compact_is_one_line_with_the_same_value(tmp_path: Path) -> None:
    value = {"curve": [{"n": i, "x": i / 3} for i in range(50)], "name": "a b"}
    indented = atomic_write_json(tmp_path / "i.json", value).read_text()
    compact = atomic_write_json(tmp_path / "c.json", value, compact=True).read_text()
    assert (
        compact.count("\n") == 1 and compact.endswith("}\n") and ", " not in compact and ": " not in compact
    )
    assert json.loads(compact) == json.loads(indented) and len(compact) < 0.8 * len(indented)
