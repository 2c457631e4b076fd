"""`info` and `audit` share one planning step (DESIGN §7), and the mapping template and
mapping errors serve a user writing a mapping by hand."""

from __future__ import annotations

import shutil
import tomllib
from pathlib import Path
from typing import Any

import numpy as np
import orjson
import pytest
from mcap.writer import Writer

import readers
from erl_audit.app.cli import main
from erl_audit.engine import audit
from erl_audit.errors import InputError
from readers import _mcap_io, mapping, routes
from readers.describe import mcap_topics, plan
from readers.plugin import ChannelDecoder, McapChannel
from tests.readers.test_attached_route import _drive, _route
from tests.readers.test_ros2 import write_ros2
from tests.real_data import real

ROOT = Path(__file__).resolve().parents[2]
T0 = 1_767_225_600_000_000_000
NS = 1_000_000_000


def _logs() -> list[Path]:
    logs = [p for p in sorted((ROOT / "sample_logs").iterdir()) if p.name != "README.md"]
    husky = real("husky_ros2", "husky_parking_lot.mcap")
    return logs + ([husky] if husky.is_file() else [])


@pytest.mark.parametrize("path", _logs(), ids=lambda p: p.name)
def test_info_and_audit_agree(path: Path) -> None:
    pl, log = plan(path)
    assert log is not None and pl.error == ""
    man = audit(readers.open_log(path)).manifest
    assert pl.frame == man["frame"]
    assert pl.channels == man["channel_map"]
    assert pl.rows == man["input"]["rows"]  # type: ignore[index]
    assert pl.belief_source == man["belief_source"]
    assert pl.alignment == man["alignment"]


def test_info_honours_route(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    p = write_ros2(tmp_path / "d.mcap", _drive())
    rf = tmp_path / "r.geojson"
    rf.write_bytes(_route([48.137, 11.575, 2000.0]))
    pl, _ = plan(p, route=routes.load_route(rf))
    assert (pl.frame, pl.belief_source) == ("1d", "dead_reckoned")
    assert pl.route_source == f"--route {rf}"
    assert main(["info", str(p), "--route", str(rf)]) == 0
    out = capsys.readouterr().out
    assert "frame 1d" in out and "belief: dead_reckoned" in out
    assert main(["info", str(p)]) == 0
    assert "frame 2d" in capsys.readouterr().out  # without it: 2-D, as the audit would be


def test_info_on_a_folder_lists_every_log(tmp_path: Path) -> None:
    for name in ("S0_eco_only.mcap", "S3_erl_gated_csv"):
        src = ROOT / "sample_logs" / name
        if src.is_dir():
            shutil.copytree(src, tmp_path / name)
        else:
            shutil.copy(src, tmp_path / name)
    text = readers.describe(tmp_path)
    assert text.startswith(f"folder {str(tmp_path)!r}: 2 logs")
    assert text.count("reads as: log") == 2
    assert "S0_eco_only" in text and "S3_erl_gated" in text


def test_metadata_file_is_not_a_channel() -> None:
    text = readers.describe(ROOT / "sample_logs" / "S0_eco_only_csv")
    line = next(ln for ln in text.splitlines() if "metadata.json" in ln)
    assert line.strip() == "metadata.json            (metadata)"
    assert "channel odometry" in text


def test_times_only_decoder_holds_no_payloads(tmp_path: Path) -> None:
    p = tmp_path / "big.mcap"
    with p.open("wb") as fh:
        w = Writer(fh)
        w.start(profile="", library="test")
        cid = w.register_channel("/camera", "raw", 0)
        for k in range(300):
            w.add_message(cid, log_time=T0 + k * NS // 30, data=b"\xff" * 10_000, publish_time=0)
        w.finish()  # type: ignore[no-untyped-call]
    seen: list[int] = []

    def times(payloads: list[bytes], t: Any) -> dict[str, Any]:
        seen.append(len(payloads))
        return {"t_ns": t}

    def factory(ch: McapChannel) -> ChannelDecoder:
        return ChannelDecoder("_t", times, "times", payloads=False)

    content = _mcap_io.read_mcap_content(p, [factory], aux=True)
    assert len(content.columns["_t"]["t_ns"]) == 300
    assert sum(seen) == 0  # 300 messages of 10 kB: not one payload kept
    infos, _ = mcap_topics(p, None)
    (info,) = infos
    assert (info.topic, info.count) == ("/camera", 300)


# ---------------------------------------------------------------------- template


def test_template_proposes_every_channel_recognised(tmp_path: Path) -> None:
    root = tmp_path / "foreign"
    root.mkdir()
    (root / "drive.csv").write_text(
        "timestamp_ms,Latitude,Longitude,Speed (km/h),yaw_rate (deg/s)\n"
        "1767225600000,42.0,-71.0,36.0,1.0\n1767225600100,42.00001,-71.0,36.0,1.0\n",
        encoding="utf-8",
    )
    (root / "radar.csv").write_text(
        "time,gap,lead_speed\n1767225600.0,30,10\n1767225600.1,30,10\n", encoding="utf-8"
    )
    tpl = tmp_path / "m.toml"
    readers.describe(root, template=tpl)
    doc = tomllib.loads(tpl.read_text(encoding="utf-8"))
    ch = doc["channels"]
    assert ch["gnss"] == {
        "file": "drive.csv",
        "time_column": "timestamp_ms",
        "time_format": "epoch_ms",
        "fields": {"lat_deg": "Latitude", "lon_deg": "Longitude"},
    }
    assert ch["odometry"]["fields"] == {
        "speed_mps": "Speed (km/h)",
        "yaw_rate_rps": "yaw_rate (deg/s)",
    }
    assert ch["odometry"]["units"] == {"speed_mps": "km/h", "yaw_rate_rps": "deg/s"}
    assert ch["lead"]["fields"] == {"gap_m": "gap", "lead_speed_mps": "lead_speed"}
    # the template reads the folder: 36 km/h is 10 m/s
    log = readers.open_log(root, mapping=mapping.load_mapping(tpl))
    assert float(log["odometry"].f("speed_mps")[0]) == pytest.approx(10.0)
    assert set(log.channels) >= {"odometry", "gnss", "lead"}


def test_template_never_overwrites_without_force(tmp_path: Path) -> None:
    tpl = tmp_path / "m.toml"
    tpl.write_text("# mine\n", encoding="utf-8")
    log = ROOT / "sample_logs" / "S0_eco_only.mcap"
    with pytest.raises(InputError, match="already exists; give another file name or --force"):
        readers.describe(log, template=tpl)
    assert tpl.read_text(encoding="utf-8") == "# mine\n"
    assert main(["info", str(log), "--mapping-template", str(tpl)]) == 2
    assert main(["info", str(log), "--mapping-template", str(tpl), "--force"]) == 0
    assert tomllib.loads(tpl.read_text(encoding="utf-8"))["channels"]["odometry"]["topic"]


def test_template_is_valid_toml_whatever_the_topic_names(tmp_path: Path) -> None:
    weird = '/odom "quoted" \\ back\x7fslash\ttab'
    p = tmp_path / "w.mcap"
    with p.open("wb") as fh:
        w = Writer(fh)
        w.start(profile="", library="test")
        sid = w.register_schema("erl_audit.Odometry", "jsonschema", b"{}")
        cid = w.register_channel(weird, "json", sid, {"erl_audit.channel": "odometry"})
        for k in range(5):
            w.add_message(cid, log_time=T0 + k * NS, data=b'{"speed_mps": 1.0}', publish_time=0)
        w.finish()  # type: ignore[no-untyped-call]
    tpl = tmp_path / "m.toml"
    readers.describe(p, template=tpl)
    lm = mapping.load_mapping(tpl)
    assert lm.channels["odometry"].topic == weird
    assert readers.open_log(p, mapping=lm).meta.channel_map == {"odometry": weird}


# ---------------------------------------------------------------------- field paths


def _json_mcap(p: Path) -> Path:
    with p.open("wb") as fh:
        w = Writer(fh)
        w.start(profile="", library="test")
        cid = w.register_channel("/vehicle/state", "json", 0)
        for k in range(5):
            msg = {"stamp": k, "motion": {"speed": {"value": 3.0, "unit": "m/s"}, "yaw": 0.1}}
            w.add_message(cid, log_time=T0 + k * NS, data=orjson.dumps(msg), publish_time=0)
        w.finish()  # type: ignore[no-untyped-call]
    return p


def test_mistyped_json_field_path_names_channel_path_and_fields(tmp_path: Path) -> None:
    p = _json_mcap(tmp_path / "j.mcap")
    good = mapping.parse_mapping(
        {
            "channels": {
                "odometry": {
                    "topic": "/vehicle/state",
                    "fields": {"speed_mps": "motion.speed.value"},
                }
            }
        }
    )
    np.testing.assert_array_equal(
        readers.open_log(p, mapping=good)["odometry"].f("speed_mps"), [3.0] * 5
    )
    bad = mapping.parse_mapping(
        {
            "channels": {
                "odometry": {
                    "topic": "/vehicle/state",
                    "fields": {"speed_mps": "motion.sped.value"},
                }
            }
        }
    )
    with pytest.raises(InputError) as info:
        readers.open_log(p, mapping=bad)
    msg = str(info.value)
    assert msg == (
        "The mapping gives channel 'odometry' column speed_mps from field 'motion.sped.value' of "
        "topic '/vehicle/state', which its messages do not have: motion has the fields speed, yaw."
    )


def test_mistyped_ros2_field_path(tmp_path: Path) -> None:
    from tests.readers.test_ros2 import odoms

    p = write_ros2(tmp_path / "o.mcap", {"/odom": ("nav_msgs/msg/Odometry", odoms(5))})
    bad = mapping.parse_mapping(
        {
            "channels": {
                "odometry": {"topic": "/odom", "fields": {"speed_mps": "twist.twist.linear.xx"}}
            }
        }
    )
    with pytest.raises(InputError, match=r"twist\.twist\.linear has the fields x, y, z\."):
        readers.open_log(p, mapping=bad)


def test_missing_csv_column_names_channel_and_columns(tmp_path: Path) -> None:
    root = tmp_path / "c"
    root.mkdir()
    (root / "w.csv").write_text("time,Speed\n1767225600.0,1\n", encoding="utf-8")
    bad = mapping.parse_mapping(
        {"channels": {"odometry": {"file": "w.csv", "fields": {"speed_mps": "speed"}}}}
    )
    with pytest.raises(
        InputError, match=r"channel 'odometry' column speed_mps from 'speed'.*columns: time, Speed"
    ):
        readers.open_log(root, mapping=bad)
