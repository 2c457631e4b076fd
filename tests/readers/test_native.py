"""readers._native helpers."""

from __future__ import annotations

import pytest

from readers._native import loads_batch


def test_loads_batch_parses_each_payload_alone() -> None:
    assert loads_batch([b'{"a": 1}', b" [2] ", b'"x"']) == [{"a": 1}, [2], "x"]
    # three payloads none of which is JSON alone, though joined with commas they read as
    # three valid array elements: each must be unreadable
    for bad in ([b'{"a":"', b'"},{"b":1},{"c":"', b'"}'], [b"1,2"], [b""], [b"{}", b" "]):
        with pytest.raises(ValueError):
            loads_batch(bad)
