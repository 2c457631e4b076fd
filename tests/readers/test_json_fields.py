"""JSON side channels read through a mapping: field paths into every message, against the
per-row walk (``_path_get`` + the column's conversion) they are defined by."""

from __future__ import annotations

from typing import Any

import numpy as np
import orjson
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from erl_audit.errors import InputError
from readers import mapping

_leaf = st.one_of(
    st.floats(allow_nan=False, allow_infinity=False),
    st.integers(-(2**53), 2**53),
    st.booleans(),
    st.none(),
    st.text(max_size=3),
)
_obj = st.recursive(
    _leaf,
    lambda inner: st.one_of(
        st.lists(inner, max_size=3),
        st.dictionaries(st.sampled_from(["pose", "x", "y", "0", "cmd"]), inner, max_size=3),
    ),
    max_leaves=8,
)
_row = st.one_of(
    st.fixed_dictionaries(
        {"pose": st.fixed_dictionaries({"x": st.floats(-1e6, 1e6), "y": _obj})},
        optional={"mode": st.sampled_from(["eco", "fallback", 3, None]), "cmd": _obj},
    ),
    _obj,
)
FIELDS = {"x_m": "pose.x", "y_m": "pose.y", "mode": "mode", "accel_cmd_mps2": "cmd.0"}


def reference(rows: list[Any], col: str, path: str, kind: str) -> np.ndarray:
    vals = [mapping._path_get(r, tuple(path.split("."))) for r in rows]
    if kind == "str":
        return np.array(["" if v is None else str(v) for v in vals], dtype=np.str_)
    return np.array([mapping._as_number(v) for v in vals], dtype=np.float64)


@settings(max_examples=80, deadline=None)
@given(st.lists(_row, min_size=1, max_size=25))
def test_field_paths_as_the_row_walk(rows: list[Any]) -> None:
    payloads = [orjson.dumps(r) for r in rows]
    t = np.arange(len(rows), dtype=np.int64)

    def decode(channel: str, fields: dict[str, str]) -> dict[str, Any] | None:
        """The decoded columns, or None when a path is in no row (that is an error)."""
        missing = any(
            all(mapping._path_get(r, tuple(p.split("."))) is None for r in rows)
            for p in fields.values()
        )
        if missing:
            with pytest.raises(InputError, match="which its messages do not have"):
                mapping._json_fields_decode(channel, fields, "/t", payloads, t)
            return None
        return dict(mapping._json_fields_decode(channel, fields, "/t", payloads, t))

    belief = decode("belief", {"x_m": "pose.x", "y_m": "pose.y"})
    if belief is not None:
        for col in ("x_m", "y_m"):
            np.testing.assert_array_equal(belief[col], reference(rows, col, FIELDS[col], "float"))
    control = decode("control", {"mode": "mode", "accel_cmd_mps2": "cmd.0"})
    if control is not None:
        assert control["mode"].tolist() == reference(rows, "mode", "mode", "str").tolist()
