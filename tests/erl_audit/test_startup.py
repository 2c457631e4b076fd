"""Start-up: the core imports nothing heavy, and its parquet arrays equal pyarrow's own."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pyarrow as pa
import pytest

from erl_audit.arrow import arrow_array

HEAVY = ("pandas", "scipy", "dask", "distributed", "rerun", "jinja2", "readers", "reports")


def test_core_import_and_outputs_pull_in_nothing_heavy() -> None:
    """Nor do the fleet tables (their columns are built like the artifacts', not by
    ``pa.array``, whose first call imports pandas)."""
    code = (
        "import sys\n"
        "import erl_audit, erl_audit.engine, erl_audit.output, erl_audit.simulate\n"
        "from erl_audit.simulate import simulate\n"
        "from erl_audit.engine import audit\n"
        "from erl_audit.output import write_core_outputs\n"
        "import tempfile\n"
        "log = simulate('S0', 'erl_gated')\n"
        "write_core_outputs(audit(log), tempfile.mkdtemp())\n"
        "from erl_audit.summary import logs_columns, table_from_rows\n"
        "row = {'log_id': 'a', 'start_ns': 1, 'start_time': 1, 'duration_s': 2.5, 'missed': True}\n"
        "table_from_rows('logs', logs_columns(), [row, {}])\n"
        f"print(sorted(m for m in {HEAVY!r} if m in sys.modules))\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True
    ).stdout
    assert out.strip().splitlines()[-1] == "[]"


@pytest.mark.parametrize(
    "values",
    [
        np.arange(5, dtype=np.int64),
        np.array([1.5, np.nan, np.inf, -0.0]),
        np.arange(10.0)[::3],  # not contiguous
        np.arange(4, dtype=np.int8),
        np.array([True, False, True] * 7),  # 21 bits: a partial last byte
        np.array(["red", "", "grün", "yellow"]),
        np.zeros(0),
        np.zeros(0, dtype=bool),
        np.zeros(0, dtype="<U3"),
    ],
)
def test_arrow_array_equals_pa_array(values: np.ndarray) -> None:
    got, want = arrow_array(values), pa.array(values)
    got.validate(full=True)
    assert got.type == want.type
    assert got.null_count == want.null_count == 0
    assert repr(got.to_pylist()) == repr(want.to_pylist())  # NaN compares by its repr
