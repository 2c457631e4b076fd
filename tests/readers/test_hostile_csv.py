"""Hostile CSV folders (issue 13, items 5, 8 and 11): one sentence instead of a traceback,
no file read outside the log's folder, no file content in an error beyond the header field
names of a file the log owns, no FIFO opened, and folder hashes that stream the log's own
files only."""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import threading
from collections.abc import Callable
from pathlib import Path

import pytest

import readers
from erl_audit.app import cli, fleet
from erl_audit.config import AuditConfig
from erl_audit.errors import ConfigError, InputError
from erl_audit.model import DriveLog
from readers import mapping as mp
from readers.native_csv import MAX_HEADER_BYTES, read_csv
from tests.hostile_inputs import peak_rss_mb

SAMPLE = Path(__file__).resolve().parents[2] / "sample_logs" / "S0_eco_only_csv"
SECRET = "TOPSECRET_c0ffee"


@pytest.fixture
def log_dir(tmp_path: Path) -> Path:
    return Path(shutil.copytree(SAMPLE, tmp_path / "log"))


def _run(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    code = cli.main(argv)
    out, err = capsys.readouterr()
    return code, out, err


def _audit_refuses(
    folder: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str], sentence: str
) -> str:
    """The CLI audits ``folder``: the log fails alone with ``sentence``, no traceback."""
    code, out, err = _run(["audit", str(folder), "-o", str(tmp_path / "out"), "--no-rrd"], capsys)
    assert code in (1, 2, 4) and "Traceback" not in err and "internal error" not in out + err
    assert sentence in out + err
    return out + err


# ------------------------------------------------------------------ item 8: no exit 3


def test_a_non_utf8_byte_in_a_header(
    log_dir: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    (log_dir / "odometry.csv").write_bytes(b"t_ns,speed\xff_mps\n1,2\n")
    sentence = "is not UTF-8 text (byte 0xff at position 10 of its header row)."
    with pytest.raises(InputError, match=r"byte 0xff at position 10"):
        read_csv(log_dir)
    _audit_refuses(log_dir, tmp_path, capsys, sentence)


def test_a_header_field_over_128_kb(
    log_dir: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    (log_dir / "odometry.csv").write_text("t_ns," + "x" * 200_000 + "\n1,2\n")
    sentence = "has a header row that is not valid CSV (field larger than field limit (131072))."
    text = _audit_refuses(log_dir, tmp_path, capsys, sentence)
    assert "x" * 100 not in text


def test_a_header_row_without_end_is_not_read_whole(log_dir: Path) -> None:
    with (log_dir / "gnss.csv").open("wb") as fh:
        fh.truncate(MAX_HEADER_BYTES * 64)  # 64 MiB of NULs, sparse on disk, no newline
    with pytest.raises(InputError, match=f"header row longer than {MAX_HEADER_BYTES} bytes"):
        read_csv(log_dir)


@pytest.mark.parametrize("key", ["extra", "route"])
def test_metadata_nested_500_deep(
    log_dir: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str], key: str
) -> None:
    meta = json.loads((log_dir / "metadata.json").read_text())
    deep: object = {"a": 1}
    for _ in range(500):
        deep = [deep] if key == "extra" else {"a": deep}
    meta[key] = {"deep": deep}
    (log_dir / "metadata.json").write_text(json.dumps(meta))
    _audit_refuses(log_dir, tmp_path, capsys, "the metadata nests deeper than 32 levels.")


def test_toml_nested_600_deep(tmp_path: Path) -> None:
    f = tmp_path / "deep.toml"
    f.write_text("a = " + "[" * 600 + "]" * 600 + "\n")
    with pytest.raises(InputError, match="nests its arrays or tables too deep"):
        mp.load_mapping(f)
    with pytest.raises(ConfigError, match="nests its arrays or tables too deep"):
        AuditConfig.from_toml(f)
    f.write_bytes(b"dt_s = 0.1 # \xff\n")
    with pytest.raises(ConfigError, match="is not UTF-8 text"):
        AuditConfig.from_toml(f)


def test_arrow_errors_do_not_quote_the_rows(log_dir: Path) -> None:
    lines = (log_dir / "odometry.csv").read_text().splitlines()
    lines.insert(3, f"{SECRET},1,2,3,4,5,6,7,8,9")
    (log_dir / "odometry.csv").write_text("\n".join(lines) + "\n")
    with pytest.raises(InputError) as err:
        read_csv(log_dir)
    assert "cannot be read (CSV parse error: Expected" in str(err.value)
    assert SECRET not in str(err.value)


# ------------------------------------------------------------------ item 5: paths


def _foreign(folder: Path, file: str) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "mapping.toml").write_text(
        f'[channels.odometry]\nfile = "{file}"\ntime_column = "t"\nfields = {{ speed_mps = "v" }}\n'
    )
    return folder


@pytest.mark.parametrize("name", ["../secret.csv", "sub/../../secret.csv", "ABS", "link.csv"])
def test_a_log_mapping_names_files_of_its_folder_only(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], name: str
) -> None:
    secret = tmp_path / "secret.csv"
    secret.write_text(f"{SECRET},v\n1,2\n")
    folder = tmp_path / "log"
    if name == "ABS":
        name = str(secret)
    if name == "link.csv":
        folder.mkdir()
        (folder / "link.csv").symlink_to(secret)
    _foreign(folder, name)
    with pytest.raises(InputError, match="not inside the log's folder") as err:
        readers.open_log(folder)
    assert SECRET not in str(err.value)
    text = _audit_refuses(folder, tmp_path, capsys, "not inside the log's folder")
    assert SECRET not in text
    for f in (tmp_path / "out").rglob("*"):
        if f.is_file():
            assert SECRET.encode() not in f.read_bytes(), f.name  # index.html, logs.parquet


def test_a_file_inside_the_folder_is_still_read(tmp_path: Path) -> None:
    folder = _foreign(tmp_path / "log", "sub/odo.csv")
    (folder / "sub").mkdir()
    (folder / "sub" / "odo.csv").write_text("t,v\n1.0,2\n1.1,2\n")
    log = readers.open_log(folder)
    assert len(log["odometry"]) == 2


def test_the_columns_error_shows_field_names_only_and_briefly(tmp_path: Path) -> None:
    folder = tmp_path / "log"
    folder.mkdir()
    (folder / "mapping.toml").write_text(
        '[channels.odometry]\nfile = "o.csv"\ntime_column = "nope"\n'
    )
    (folder / "o.csv").write_text("t,\x1b[2J" + "v" * 200_000 + "\n1,2\n")
    with pytest.raises(InputError) as err:
        readers.open_log(folder)
    msg = str(err.value)
    assert "(columns: 't', '\\x1b[2J" in msg and "\x1b" not in msg and len(msg) < 400


# ------------------------------------------------------------------ item 11: FIFOs, hashing


def _finishes(fn: Callable[[], object], seconds: float = 30.0) -> None:
    done = threading.Event()

    def run() -> None:
        try:
            fn()
        finally:
            done.set()

    threading.Thread(target=run, daemon=True).start()
    assert done.wait(seconds), "blocked (a FIFO was opened?)"


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="needs FIFOs")
def test_info_and_hashing_never_open_a_fifo(
    log_dir: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    os.mkfifo(log_dir / "lead.csv")  # a channel file name, but not a regular file
    os.mkfifo(log_dir / "notes.csv")
    codes: list[int] = []
    _finishes(lambda: codes.append(cli.main(["info", str(log_dir)])))
    out, _ = capsys.readouterr()
    assert codes == [0] and "notes.csv" in out and "not a regular file" in out
    _finishes(lambda: fleet.input_sha256(log_dir))
    logs: list[object] = []
    _finishes(lambda: logs.append(readers.open_log(log_dir)))
    (log,) = logs
    assert isinstance(log, DriveLog)
    (skip,) = [q for q in log.quality if q.channel == "lead" and q.kind == "skipped"]
    assert "lead.csv is not a regular file" in skip.detail and skip.severity == "major"


def _own_hash(folder: Path, names: list[str]) -> str:
    digest = hashlib.sha256()
    for name in sorted(names):
        data = (folder / name).read_bytes()
        digest.update(f"{name}\0{len(data)}\0".encode())
        digest.update(data)
    return digest.hexdigest()


def test_a_folder_hash_covers_the_log_files_only(log_dir: Path) -> None:
    names = sorted(p.name for p in log_dir.iterdir())
    with (log_dir / "dump.bin").open("wb") as fh:
        fh.truncate(1 << 30)  # 1 GiB stray file, sparse: not the log's, never read
    (log_dir / "notes.txt").write_text("unrelated")
    want = _own_hash(log_dir, names)
    assert fleet.input_sha256(log_dir) == want == read_csv(log_dir).meta.source_sha256
    # and the same for a foreign folder: its mapping.toml and the files it names
    folder = _foreign(log_dir.parent / "foreign", "odo.csv")
    (folder / "odo.csv").write_text("t,v\n1.0,2\n1.1,2\n")
    (folder / "other.csv").write_text("t,v\n")
    want = _own_hash(folder, ["mapping.toml", "odo.csv"])
    assert fleet.input_sha256(folder) == want == readers.open_log(folder).meta.source_sha256


def test_folder_hashing_streams(log_dir: Path) -> None:
    with (log_dir / "truth.csv").open("wb") as fh:
        fh.truncate(256 << 20)  # an own file of 256 MiB (sparse): hashed, in blocks
    code = """
    import sys
    from erl_audit.app.fleet import input_sha256
    print(input_sha256(sys.argv[1]))
    """
    rss, out = peak_rss_mb(code, str(log_dir))
    base, _ = peak_rss_mb("from erl_audit.app.fleet import input_sha256\nimport readers")
    assert out.strip() == fleet.input_sha256(log_dir)
    assert rss - base < 64, f"peak RSS {rss:.0f} MB, {base:.0f} MB without hashing"
