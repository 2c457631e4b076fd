"""Property-based fuzzing of the CSV, JSON and ODE SPaT decoders: only erl_audit errors escape."""

from __future__ import annotations

import contextlib
import functools
import io
import json
import random
import shutil
import tempfile
import zlib
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from erl_audit.errors import ErlAuditError
from readers import foreign_csv, foxglove, mapping, ode_spat, ros2
from readers.plugin import DECODE_ERRORS

FAST = settings(max_examples=600, deadline=None, suppress_health_check=[HealthCheck.too_slow])

json_values = st.recursive(
    st.none() | st.booleans() | st.integers(-(2**70), 2**70) | st.floats() | st.text(max_size=12),
    lambda kids: (
        st.lists(kids, max_size=4) | st.dictionaries(st.text(max_size=10), kids, max_size=5)
    ),
    max_leaves=25,
)
ode_keys = st.sampled_from(
    [
        "payload",
        "data",
        "intersectionStateList",
        "intersectionStatelist",
        "states",
        "movementList",
        "signalGroup",
        "state_time_speed",
        "movementEventList",
        "eventState",
        "timing",
        "minEndTime",
        "maxEndTime",
        "likelyTime",
        "moy",
        "timeStamp",
        "id",
        "metadata",
        "odeReceivedAt",
    ]
)
ode_like = st.recursive(
    st.none()
    | st.integers(-5, 40000)
    | st.text(max_size=8)
    | st.sampled_from(["STOP_AND_REMAIN", "DARK", "@MINUTE_OF_YEAR@"]),
    lambda kids: st.lists(kids, max_size=3) | st.dictionaries(ode_keys, kids, max_size=4),
    max_leaves=30,
)


@pytest.mark.slow  # fuzz: hundreds of hypothesis cases (the full suite runs them)
@FAST
@given(st.lists(ode_like, min_size=1, max_size=4), st.integers(-(2**62), 2**62))
def test_ode_decoder(msgs: list[Any], t0: int) -> None:
    cols, skipped, _ = ode_spat.decode_ode_messages(msgs, np.full(len(msgs), t0, dtype=np.int64))
    assert 0 <= skipped <= len(msgs)
    assert len({len(v) for v in cols.values()}) == 1


def _dumps(v: Any) -> bytes:
    return json.dumps(v).encode()  # stdlib: big integers and NaN too (orjson then rejects them)


def _as_engine(fn: Any, payloads: list[bytes]) -> int:
    """Decode as the engine does (batch, then one by one on DECODE_ERRORS); rows returned."""
    t = np.arange(len(payloads), dtype=np.int64)
    try:
        return len(fn(payloads, t)["t_ns"])
    except DECODE_ERRORS:
        rows = 0
        for i, p in enumerate(payloads):
            with contextlib.suppress(*DECODE_ERRORS):
                rows += len(fn([p], t[i : i + 1])["t_ns"])
        return rows


@pytest.mark.slow  # fuzz: hundreds of hypothesis cases (the full suite runs them)
@FAST
@given(st.lists(st.binary(max_size=60) | json_values.map(_dumps), min_size=1, max_size=4))
def test_json_channel_decoders(payloads: list[bytes]) -> None:
    # anything else than the engine's DECODE_ERRORS (counted as undecodable) would escape
    for fn in (
        ode_spat._decode_batch,
        foxglove.decode_location_fix_json,
        foxglove.decode_pose_json,
    ):
        assert _as_engine(fn, payloads) >= 0


@pytest.mark.slow  # fuzz: hundreds of hypothesis cases (the full suite runs them)
@FAST
@given(st.lists(st.binary(max_size=200), min_size=1, max_size=5))
def test_cdr_decoders_never_raise(payloads: list[bytes]) -> None:
    t = np.arange(len(payloads), dtype=np.int64)
    for fn in (
        ros2.decode_navsatfix,
        ros2.decode_odometry,
        ros2.decode_pose,
        ros2.decode_pose_cov,
        ros2.decode_imu,
    ):
        cols = fn(payloads, t)
        n_bad = int(cols.get("__skipped__", np.zeros(1, np.int64))[0])
        assert len(cols["t_ns"]) + n_bad == len(payloads)


cells = st.text(alphabet='0123456789.-+eE:TZ ,"abc\n', max_size=14)


@pytest.mark.slow  # fuzz: hundreds of hypothesis cases (the full suite runs them)
@settings(max_examples=250, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    st.lists(st.lists(cells, min_size=3, max_size=3), max_size=6),
    st.sampled_from([None, "epoch_s", "epoch_ms", "epoch_ns", "iso8601"]),
    st.sampled_from([{}, {"speed_mps": "km/h"}]),
)
def test_foreign_csv(rows: list[list[str]], fmt: str | None, units: dict[str, str]) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        f = Path(tmp) / "odo.csv"
        text = "t,v,w\n" + "\n".join(",".join(r) for r in rows)
        f.write_text(text, encoding="utf-8")
        body: dict[str, Any] = {"time_column": "t", "fields": {"speed_mps": "v"}, "units": units}
        if fmt is not None:
            body["time_format"] = fmt
        lm = mapping.parse_mapping({"channels": {"odometry": body}})
        with contextlib.suppress(ErlAuditError):
            foreign_csv.read_foreign_csv(f, mapping=lm)


@pytest.mark.slow  # fuzz: hundreds of hypothesis cases (the full suite runs them)
@settings(max_examples=250, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    st.lists(st.binary(max_size=80) | ode_like.map(lambda m: b"SPAT,12," + _dumps(m)), max_size=5)
)
def test_spat_file(lines: list[bytes]) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        f = Path(tmp) / "s.jsonl"
        f.write_bytes(b"\n".join(lines))
        with contextlib.suppress(ErlAuditError):
            ode_spat.read_spat_file(f, start_ns=10**18)


@pytest.mark.slow  # fuzz: hundreds of hypothesis cases (the full suite runs them)
@settings(max_examples=300, deadline=None)
@given(st.dictionaries(st.sampled_from(["log", "channels", "x"]), json_values, max_size=3))
def test_mapping_documents(doc: dict[str, Any]) -> None:
    with contextlib.suppress(ErlAuditError):
        mapping.parse_mapping(doc)


# ---------------------------------------------------------------------------------------
# Whole files through the CLI (issue 13): random MCAP record streams and random CSV
# folders, audited or described in-process by ``erl_audit.app.cli.main``. Whatever the bytes,
# the exit code is 0, 1, 2 or 4, stderr holds no traceback and nothing is an internal error;
# the peak RSS of a fresh interpreter running a share of the same cases stays under 500 MB.
# Hypothesis draws one seed per case and a seeded generator writes the bytes: thousands of
# cases in seconds (deep strategies cost ~50 ms a case to draw), reproducible from the seed.

_T0 = 1_700_000_000 * 1_000_000_000
_MAGIC = b"\x89MCAP0\r\n"
_NATIVE = ("odometry", "gnss", "spat", "belief")
_TOPICS = ("/odom", "/gnss", "/spat", "/belief", "/x")


def _s(b: bytes) -> bytes:
    return len(b).to_bytes(4, "little") + b


def _rec(op: int, body: bytes) -> bytes:
    return bytes([op]) + (len(body) % 2**64).to_bytes(8, "little") + body


def _json_value(rng: random.Random, depth: int = 0) -> Any:
    pick = rng.randrange(9 if depth < 3 else 6)
    if pick == 0:
        return None
    if pick == 1:
        return rng.choice([True, False])
    if pick == 2:
        return rng.choice([0, -1, 2**63, -(2**64), 2**70, rng.randrange(-1000, 1000)])
    if pick == 3:
        return rng.choice([0.5, -1e300, 1e308, float("nan"), float("inf"), rng.uniform(-1e4, 1e4)])
    if pick in (4, 5):
        return rng.choice(["", "red", "green", "x" * rng.randrange(20), "\x1b[2J", "é"])
    if pick in (6, 7):
        keys = ["log_id", "route", "stop_bars", "s_m", "signal_group", "extra", "plan", "k"]
        return {rng.choice(keys): _json_value(rng, depth + 1) for _ in range(rng.randrange(4))}
    return [_json_value(rng, depth + 1) for _ in range(rng.randrange(4))]


def _json_bytes(rng: random.Random) -> bytes:
    return json.dumps(_json_value(rng)).encode()


def _time(rng: random.Random) -> int:
    if rng.randrange(12):
        return _T0 + rng.randrange(600) * 100_000_000
    return rng.choice([0, 2**63 - 1, 2**64 - 1, _T0 + 30 * 86400 * 10**9, _T0 - 1])


def _payload(rng: random.Random) -> bytes:
    pick = rng.randrange(6)
    if pick < 3:
        row: dict[str, object] = {
            "speed_mps": rng.choice([rng.uniform(0, 30), None, -1e300]),
            "s_m": rng.uniform(0, 1e3),
        }
        if rng.randrange(3) == 0:
            row["valid"] = rng.choice([True, False, 1, "x"])
        return json.dumps(row).encode()
    if pick == 3:
        group = rng.choice([1, 2, -1, 2**64 - 1, 1e300])
        phase = rng.choice(["red", "green", "x", 3])
        return json.dumps({"movements": [{"signal_group": group, "phase": phase}]}).encode()
    if pick == 4:
        return _json_bytes(rng)
    return rng.randbytes(rng.randrange(40))


def _schema(rng: random.Random, sid: int) -> bytes:
    from readers._native import json_schema_bytes, schema_name

    channel = _NATIVE[(sid - 1) % len(_NATIVE)]
    name = schema_name(channel) if rng.randrange(8) else "other.Schema"
    data = json_schema_bytes(channel) if rng.randrange(4) else rng.randbytes(8)
    body = sid.to_bytes(2, "little") + _s(name.encode()) + _s(b"jsonschema") + _s(data)
    return _rec(0x03, body)


def _channel(rng: random.Random, cid: int, sid: int) -> bytes:
    topic = _TOPICS[(cid - 1) % len(_TOPICS)] if rng.randrange(6) else rng.choice(_TOPICS)
    body = cid.to_bytes(2, "little") + sid.to_bytes(2, "little") + _s(topic.encode())
    return _rec(
        0x04, body + _s(b"json" if rng.randrange(8) else b"cdr") + (0).to_bytes(4, "little")
    )


def _message(rng: random.Random, cid: int) -> bytes:
    t = _time(rng).to_bytes(8, "little")
    head = cid.to_bytes(2, "little") + rng.randrange(2**32).to_bytes(4, "little")
    return _rec(0x05, head + t + t + _payload(rng))


def _inner(rng: random.Random) -> bytes:
    pick = rng.randrange(8)
    if pick == 0:
        return _schema(rng, rng.randrange(1, 5))
    if pick == 1:
        return _channel(rng, rng.randrange(1, 6), rng.randrange(0, 5))
    return _message(rng, rng.randrange(1, 6))


def _chunk(rng: random.Random) -> bytes:
    import lz4.frame
    import zstandard

    raw = b"".join(_inner(rng) for _ in range(rng.randrange(12)))
    comp = rng.choice(["", "zstd", "zstd", "lz4", "brotli"])
    if comp == "zstd":
        data = zstandard.ZstdCompressor(level=1).compress(raw)
    elif comp == "lz4":
        data = lz4.frame.compress(raw)
    else:
        data = raw
    if rng.randrange(6) == 0 and data:  # a damaged byte
        at = rng.randrange(len(data))
        data = data[:at] + bytes([data[at] ^ 0xFF]) + data[at + 1 :]
    delta = rng.choice([0, 0, 0, 0, -1, 1, 1000, 2**40, 2**63])
    declared = max(0, min(len(raw) + delta, 2**64 - 1))
    crc = rng.choice([zlib.crc32(raw), 0, 12345])
    head = (
        _T0.to_bytes(8, "little") * 2
        + declared.to_bytes(8, "little")
        + crc.to_bytes(4, "little")
        + _s(comp.encode())
        + len(data).to_bytes(8, "little")
    )
    return _rec(0x06, head + data)


def _metadata(rng: random.Random) -> bytes:
    value = _json_value(rng)
    pairs = value if isinstance(value, dict) else {"log_id": value}
    body = b"".join(_s(str(k).encode()) + _s(json.dumps(v).encode()) for k, v in pairs.items())
    return _rec(0x0C, _s(b"erl_audit") + _s(body))


def random_mcap(seed: int) -> bytes:
    """A record stream around a plausible core (native schemas, channels, messages on
    odometry and GNSS), with random records, chunks, metadata, damage and truncation."""
    rng = random.Random(seed)
    records = [_schema(rng, 1), _schema(rng, 2), _channel(rng, 1, 1), _channel(rng, 2, 2)]
    records += [_message(rng, rng.choice([1, 2])) for _ in range(rng.randrange(30))]
    for _ in range(rng.randrange(8)):
        pick = rng.randrange(6)
        if pick == 0:
            records.append(_chunk(rng))
        elif pick == 1:
            records.append(_metadata(rng))
        elif pick == 2:
            records.append(rng.randbytes(rng.randrange(1, 30)))
        elif pick == 3:
            records.append(
                _rec(rng.choice([0x01, 0x0F, 0x0B, 0x07, 0x08]), rng.randbytes(rng.randrange(30)))
            )
        else:
            records.append(_inner(rng))
    if rng.randrange(3) == 0:
        rng.shuffle(records)
    data = (_MAGIC if rng.randrange(10) else rng.randbytes(8)) + b"".join(records)
    if rng.randrange(2):
        data += _rec(0x02, rng.randbytes(20) if rng.randrange(4) == 0 else bytes(20)) + _MAGIC
    if rng.randrange(5) == 0:
        data = data[: rng.randrange(len(data) + 1)]
    return data


_HEADER_NAMES: tuple[str, ...] = ("t_ns", "t_s", "time", "speed_mps", "s_m", "x_m", "y_m")
_HEADER_NAMES += ("valid", "signal_group", "phase", "mode", "t", "v", "", '"')
_CELLS = ("", "nan", "inf", "true", "red", "2026-01-01T00:00:00Z", '"', "\x1b[2J", "1e999")


def _cell(rng: random.Random) -> str:
    pick = rng.randrange(5)
    if pick == 0:
        return str(rng.choice([0, -1, 2**63, 2**70, _T0 + rng.randrange(10**10)]))
    if pick == 1:
        return repr(rng.uniform(-1e3, 1e3))
    if pick == 2:
        return str(_T0 + rng.randrange(600) * 100_000_000)
    return rng.choice(_CELLS)


def _csv(rng: random.Random) -> bytes:
    if rng.randrange(10) == 0:
        return rng.randbytes(rng.randrange(200))
    header = [rng.choice(_HEADER_NAMES) for _ in range(rng.randrange(1, 5))]
    rows = [
        [_cell(rng) for _ in range(len(header) + rng.choice([0, 0, 0, 1, -1]))]
        for _ in range(rng.randrange(25))
    ]
    text = "\n".join(",".join(r) for r in [header, *rows])
    data = text.encode()
    if rng.randrange(10) == 0:
        data = data.replace(b"s", b"\xff", 1)
    return data


_MAPPINGS = (
    b'[channels.odometry]\nfile = "odometry.csv"\n',
    b'[channels.odometry]\nfile = "../x.csv"\n',
    b'[channels.odometry]\nfile = "odometry.csv"\ntime_column = "t"\nfields = { speed_mps = "v" }\n',
    b'[channels.gnss]\nfile = "gnss.csv"\ntime_column = "t_s"\nunits = { s_m = "km" }\n',
    b"[channels\n",
    b"a = " + b"[" * 600 + b"]" * 600 + b"\n",
)


def random_csv_folder(seed: int) -> dict[str, bytes]:
    """A CSV log folder: some channel files, metadata.json and mapping.toml, each random."""
    rng = random.Random(seed)
    names = ["odometry.csv", "gnss.csv", "spat.csv", "belief.csv", "metadata.json", "mapping.toml"]
    chosen = [n for n in names if rng.randrange(3) == 0] or ["odometry.csv"]
    out: dict[str, bytes] = {}
    for name in chosen:
        if name == "metadata.json":
            out[name] = _json_bytes(rng) if rng.randrange(6) else rng.randbytes(20)
        elif name == "mapping.toml":
            out[name] = rng.choice(_MAPPINGS)
        else:
            out[name] = _csv(rng)
    return out


def run_cli_case(path: Path, audit: bool) -> None:
    """One case: the CLI on ``path``; asserts the exit code and a clean stderr."""
    from erl_audit.app.cli import main

    out, err = io.StringIO(), io.StringIO()
    argv = ["info", str(path)]
    if audit:
        argv = ["audit", str(path), "-o", str(path.parent / "out"), "--no-html", "--no-rrd"]
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main(argv)
    text = out.getvalue() + err.getvalue()
    assert code in (0, 1, 2, 4), (code, text[-2000:])
    assert "Traceback" not in text and "internal error" not in text, text[-2000:]


def mcap_case(root: Path, seed: int, audit: bool) -> None:
    f = root / "fuzz.mcap"
    f.write_bytes(random_mcap(seed))
    run_cli_case(f, audit)
    shutil.rmtree(root / "out", ignore_errors=True)


def csv_case(root: Path, seed: int, audit: bool) -> None:
    folder = root / "log"
    shutil.rmtree(folder, ignore_errors=True)
    shutil.rmtree(root / "out", ignore_errors=True)
    folder.mkdir()
    for name, data in random_csv_folder(seed).items():
        (folder / name).write_bytes(data)
    run_cli_case(folder, audit)


#: 1,000 + 1,000 cases; one in eight runs a whole audit (fleet tables, audit.json), the
#: others `info` (the same read and planning)
CLI_FUZZ = settings(
    max_examples=1000,
    deadline=None,
    database=None,
    suppress_health_check=[HealthCheck.too_slow],
)
_audit = st.integers(0, 7).map(lambda k: k == 0)


@pytest.fixture(scope="module")
def fuzz_root(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Path]:
    """A folder for the cases, and the CLI's parser built once (building it is most of
    the cost of an `info` case; main() is otherwise what it is)."""
    from erl_audit.app import cli

    with pytest.MonkeyPatch.context() as mp_:
        mp_.setattr(cli, "build_parser", functools.lru_cache(maxsize=1)(cli.build_parser))
        yield tmp_path_factory.mktemp("fuzz")


@pytest.mark.slow  # integration: the CLI end to end, 1,000 cases
@CLI_FUZZ
@given(seed=st.integers(0, 2**64 - 1), audit=_audit)
def test_cli_on_random_mcap_record_streams(fuzz_root: Path, seed: int, audit: bool) -> None:
    mcap_case(fuzz_root, seed, audit)


@pytest.mark.slow  # integration: the CLI end to end, 1,000 cases
@CLI_FUZZ
@given(seed=st.integers(0, 2**64 - 1), audit=_audit)
def test_cli_on_random_csv_folders(fuzz_root: Path, seed: int, audit: bool) -> None:
    csv_case(fuzz_root, seed, audit)


@pytest.mark.slow  # integration: the CLI in a subprocess
def test_cli_fuzz_peak_rss(tmp_path: Path) -> None:
    """Peak RSS of a fresh interpreter running 100 cases of each kind (one in four an
    audit)."""
    from tests.hostile_inputs import peak_rss_mb

    code = """
    import sys
    from pathlib import Path
    from tests.readers.test_fuzz import csv_case, mcap_case
    root = Path(sys.argv[1])
    for seed in range(100):
        mcap_case(root, seed, seed % 4 == 0)
        csv_case(root, seed, seed % 4 == 0)
    """
    rss, _ = peak_rss_mb(code, str(tmp_path))
    assert rss < 500, f"peak RSS {rss:.0f} MB"
