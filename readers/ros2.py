"""ROS 2 CDR messages in MCAP, decoded with numpy over whole batches.

The audit needs five fixed-layout message types (DESIGN §7):

======================================  ==========  ==========================================
schema                                  channel     columns
======================================  ==========  ==========================================
``sensor_msgs/msg/NavSatFix``           gnss        lat_deg, lon_deg, alt_m, valid (status >= 0),
                                                    h_acc_m = sqrt(mean of the E and N variances)
``nav_msgs/msg/Odometry``               odometry    speed_mps = twist.linear.x,
                                                    yaw_rate_rps = twist.angular.z,
                                                    x_m, y_m, yaw_rad from the pose
``geometry_msgs/msg/PoseWithCovariance  lidar       x_m, y_m (a localizer's pose), valid
Stamped`` and ``PoseStamped``
``sensor_msgs/msg/Imu``                 _imu        ax/ay/az_mps2 (see :mod:`readers.mapping`:
                                                    accel_mps2 only from a level IMU)
======================================  ==========  ==========================================

A topic whose name says it is a reference (``truth``, ``ground_truth``, ``reference``,
``rtk``) feeds the ``truth`` channel instead and is never fused as a sensor. Every
decoder also returns ``stamp_ns``, the header stamp, for a mapping that asks for header
time. Topics of any other schema are never decoded (the engine only counts them).

Decoding: the payloads of a batch are joined into one ``uint8`` buffer; the header's
``frame_id`` (and Odometry's ``child_frame_id``) lengths are read per message with one
vectorized gather, so the offset of every later field is an int64 array (CDR aligns
8-byte values to 8 from the start of the body, after the 4-byte encapsulation header);
each needed field is then gathered with one fancy index. No Python loop runs over
messages. A payload that is too short, not little-endian CDR or whose string lengths
run past its end is dropped and counted (:data:`readers.plugin.SKIPPED_KEY`).
"""

from __future__ import annotations

import functools
import re
from collections.abc import Callable

import numpy as np
import numpy.typing as npt
from numpy.lib.stride_tricks import as_strided

from readers import plugin
from readers.plugin import SKIPPED_KEY, ChannelDecoder, Columns, McapChannel

__all__ = [
    "MSGDEFS",
    "TRUTH_TOPIC",
    "decode_imu",
    "decode_navsatfix",
    "decode_odometry",
    "decode_pose",
    "decode_pose_cov",
    "is_truth_topic",
    "ros2_factory",
    "ros_type",
]

U8 = npt.NDArray[np.uint8]
I64 = npt.NDArray[np.int64]
F64 = npt.NDArray[np.float64]

#: Topic names that mark a reference receiver or simulation truth (never fused).
TRUTH_TOPIC = re.compile(r"truth|reference|rtk", re.IGNORECASE)

_SEP = "=" * 80 + "\n"
_HEADER = "MSG: std_msgs/Header\nbuiltin_interfaces/Time stamp\nstring frame_id\n"
_TIME = "MSG: builtin_interfaces/Time\nint32 sec\nuint32 nanosec\n"
_POINT = "MSG: geometry_msgs/Point\nfloat64 x\nfloat64 y\nfloat64 z\n"
_QUAT = "MSG: geometry_msgs/Quaternion\nfloat64 x 0\nfloat64 y 0\nfloat64 z 0\nfloat64 w 1\n"
_VEC3 = "MSG: geometry_msgs/Vector3\nfloat64 x\nfloat64 y\nfloat64 z\n"
_POSE = "MSG: geometry_msgs/Pose\nPoint position\nQuaternion orientation\n"
_POSE_COV = "MSG: geometry_msgs/PoseWithCovariance\nPose pose\nfloat64[36] covariance\n"
_TWIST = "MSG: geometry_msgs/Twist\nVector3 linear\nVector3 angular\n"
_TWIST_COV = "MSG: geometry_msgs/TwistWithCovariance\nTwist twist\nfloat64[36] covariance\n"


def _msgdef(main: str, *deps: str) -> str:
    return main + "".join(_SEP + d for d in deps)


#: Message definitions (rosbag2 style: main text, then each dependency) of the decoded
#: types, for writing ROS 2 MCAP files with ``mcap_ros2.writer`` (tests, benchmarks).
MSGDEFS: dict[str, str] = {
    "sensor_msgs/msg/NavSatFix": _msgdef(
        "std_msgs/Header header\nNavSatStatus status\nfloat64 latitude\nfloat64 longitude\n"
        "float64 altitude\nfloat64[9] position_covariance\nuint8 position_covariance_type\n",
        _HEADER,
        _TIME,
        "MSG: sensor_msgs/NavSatStatus\nint8 status\nuint16 service\n",
    ),
    "nav_msgs/msg/Odometry": _msgdef(
        "std_msgs/Header header\nstring child_frame_id\n"
        "geometry_msgs/PoseWithCovariance pose\ngeometry_msgs/TwistWithCovariance twist\n",
        _HEADER,
        _TIME,
        _POSE_COV,
        _POSE,
        _POINT,
        _QUAT,
        _TWIST_COV,
        _TWIST,
        _VEC3,
    ),
    "geometry_msgs/msg/PoseWithCovarianceStamped": _msgdef(
        "std_msgs/Header header\nPoseWithCovariance pose\n",
        _HEADER,
        _TIME,
        _POSE_COV,
        _POSE,
        _POINT,
        _QUAT,
    ),
    "geometry_msgs/msg/PoseStamped": _msgdef(
        "std_msgs/Header header\nPose pose\n", _HEADER, _TIME, _POSE, _POINT, _QUAT
    ),
    "sensor_msgs/msg/Imu": _msgdef(
        "std_msgs/Header header\ngeometry_msgs/Quaternion orientation\n"
        "float64[9] orientation_covariance\ngeometry_msgs/Vector3 angular_velocity\n"
        "float64[9] angular_velocity_covariance\ngeometry_msgs/Vector3 linear_acceleration\n"
        "float64[9] linear_acceleration_covariance\n",
        _HEADER,
        _TIME,
        _QUAT,
        _VEC3,
    ),
}

Decode = Callable[[list[bytes], I64], Columns]

_F8 = np.dtype("<f8")
_U4 = np.dtype("<u4")
_I4 = np.dtype("<i4")
_U2 = np.dtype("<u2")
_AR8 = np.arange(8, dtype=np.int64)
_AR4 = np.arange(4, dtype=np.int64)


def ros_type(schema_name: str) -> str:
    """``sensor_msgs/NavSatFix`` and ``sensor_msgs/msg/NavSatFix`` -> the latter."""
    parts = schema_name.strip().split("/")
    if len(parts) == 2:
        return f"{parts[0]}/msg/{parts[1]}"
    return schema_name.strip()


def is_truth_topic(topic: str) -> bool:
    """A topic named like a reference (truth, ground_truth, reference, rtk)."""
    return bool(TRUTH_TOPIC.search(topic))


class _Batch:
    """The payloads of one batch as one buffer; offsets are relative to each CDR body."""

    __slots__ = ("body", "buf", "n", "ok", "size")

    def __init__(self, payloads: list[bytes], min_body: int) -> None:
        n = len(payloads)
        lens = np.fromiter(map(len, payloads), dtype=np.int64, count=n)
        self.buf: U8 = np.frombuffer(b"".join(payloads), dtype=np.uint8)
        starts = np.zeros(n, dtype=np.int64)
        if n > 1:
            np.cumsum(lens[:-1], out=starts[1:])
        self.n = n
        self.size = lens - 4  # body length
        ok = self.size >= min_body
        head = np.where(ok, starts, 0)
        if len(self.buf) >= 2:
            ok &= (self.buf[head] == 0) & (self.buf[np.minimum(head + 1, len(self.buf) - 1)] == 1)
        else:
            ok &= False
        self.ok = ok
        self.body = starts + 4

    def need(self, rel_end: I64) -> None:
        """Mark messages whose body is shorter than ``rel_end`` as bad."""
        self.ok &= (rel_end >= 0) & (rel_end <= self.size)

    def _pos(self, rel: I64 | int, width: int) -> I64:
        pos = self.body + rel
        bad = ~self.ok | (pos + width > len(self.buf)) | (pos < 0)
        return np.where(bad, 0, pos)

    def take(self, rel: I64 | int, dtype: np.dtype[np.generic]) -> npt.NDArray[np.generic]:
        width = dtype.itemsize
        pos = self._pos(rel, width)
        if len(self.buf) < width:
            return np.zeros(self.n, dtype=dtype)
        step = int(pos[1] - pos[0]) if self.n > 1 else 0
        if step > 0 and bool((np.diff(pos) == step).all()):
            # messages of one size: the field is every step-th byte run, a strided view
            # (each position is in the buffer, so the last one and its width are too)
            rows = as_strided(self.buf[int(pos[0]) :], (self.n, width), (step, 1))
            raw = rows.copy()
        else:
            ar = _AR8 if width == 8 else _AR4 if width == 4 else np.arange(width, dtype=np.int64)
            raw = self.buf[pos[:, None] + ar]
        out: npt.NDArray[np.generic] = raw.view(dtype).reshape(self.n)
        return out

    def take_f8(self, rel: I64 | int) -> F64:
        out: F64 = self.take(rel, _F8).astype(np.float64, copy=False)
        return out

    def take_u1(self, rel: I64 | int) -> U8:
        return self.buf[self._pos(rel, 1)] if len(self.buf) else np.zeros(self.n, np.uint8)

    def string_end(self, rel: I64 | int) -> I64:
        """Offset just after a CDR string (u32 length incl. NUL, then bytes) at ``rel``."""
        rel_a = _align(np.asarray(rel, dtype=np.int64) + np.zeros(self.n, dtype=np.int64), 4)
        self.need(rel_a + 4)
        length = self.take(rel_a, _U4).astype(np.int64)
        end = rel_a + 4 + length
        self.need(end)
        return end

    def stamp_ns(self) -> I64:
        sec = self.take(0, _I4).astype(np.int64)
        nsec = self.take(4, _U4).astype(np.int64)
        return sec * 1_000_000_000 + nsec

    def finish(self, cols: Columns) -> Columns:
        """Keep the good rows; count the bad ones."""
        ok = self.ok
        bad = int(self.n - np.count_nonzero(ok))
        if bad:
            cols = {k: v[ok] for k, v in cols.items()}
            cols[SKIPPED_KEY] = np.array([bad], dtype=np.int64)
        return cols


def _quiet(fn: Decode) -> Decode:
    """Bad rows (dropped afterwards) hold garbage numbers: no float warnings over them."""

    @functools.wraps(fn)
    def run(payloads: list[bytes], t_ns: I64) -> Columns:
        with np.errstate(all="ignore"):
            return fn(payloads, t_ns)

    return run


def _align(rel: I64, k: int) -> I64:
    return (rel + (k - 1)) & ~(k - 1)


def _yaw(qx: F64, qy: F64, qz: F64, qw: F64) -> F64:
    return np.arctan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))


@_quiet
def decode_navsatfix(payloads: list[bytes], t_ns: I64) -> Columns:
    """NavSatFix -> t_ns, stamp_ns, lat_deg, lon_deg, alt_m, valid, h_acc_m, status."""
    b = _Batch(payloads, 12)
    p = b.string_end(8)  # after header.frame_id
    b.need(p + 1)
    status = b.take_u1(p).view(np.int8).astype(np.int64)
    svc = _align(p + 1, 2)
    lat_at = _align(svc + 2, 8)
    b.need(lat_at + 97)
    lat = b.take_f8(lat_at)
    lon = b.take_f8(lat_at + 8)
    alt = b.take_f8(lat_at + 16)
    var_e = b.take_f8(lat_at + 24)
    var_n = b.take_f8(lat_at + 24 + 32)
    cov_type = b.take_u1(lat_at + 96)
    h_acc = np.sqrt(np.maximum(0.5 * (var_e + var_n), 0.0))
    h_acc = np.where(cov_type == 0, np.nan, h_acc)
    valid = (status >= 0) & np.isfinite(lat) & np.isfinite(lon)
    return b.finish(
        {
            "t_ns": t_ns,
            "stamp_ns": b.stamp_ns(),
            "lat_deg": lat,
            "lon_deg": lon,
            "alt_m": alt,
            "valid": valid,
            "h_acc_m": h_acc,
        }
    )


@_quiet
def decode_odometry(payloads: list[bytes], t_ns: I64) -> Columns:
    """Odometry -> t_ns, stamp_ns, speed_mps, yaw_rate_rps, x_m, y_m, yaw_rad."""
    b = _Batch(payloads, 16)
    p = b.string_end(8)
    p = b.string_end(p)  # child_frame_id
    q = _align(p, 8)
    b.need(q + 680)
    qx, qy, qz, qw = (b.take_f8(q + 24 + 8 * i) for i in range(4))
    return b.finish(
        {
            "t_ns": t_ns,
            "stamp_ns": b.stamp_ns(),
            "speed_mps": b.take_f8(q + 344),
            "yaw_rate_rps": b.take_f8(q + 344 + 40),
            "x_m": b.take_f8(q),
            "y_m": b.take_f8(q + 8),
            "yaw_rad": _yaw(qx, qy, qz, qw),
        }
    )


def _decode_pose(payloads: list[bytes], t_ns: I64, size: int) -> Columns:
    b = _Batch(payloads, 12)
    p = b.string_end(8)
    q = _align(p, 8)
    b.need(q + size)
    x = b.take_f8(q)
    y = b.take_f8(q + 8)
    qx, qy, qz, qw = (b.take_f8(q + 24 + 8 * i) for i in range(4))
    cols: Columns = {
        "t_ns": t_ns,
        "stamp_ns": b.stamp_ns(),
        "x_m": x,
        "y_m": y,
        "yaw_rad": _yaw(qx, qy, qz, qw),
        "valid": np.isfinite(x) & np.isfinite(y),
    }
    if size > 56:  # with covariance: the horizontal sigma, like a GNSS h_acc
        var_x = b.take_f8(q + 56)
        var_y = b.take_f8(q + 56 + 7 * 8)
        cols["h_acc_m"] = np.sqrt(np.maximum(0.5 * (var_x + var_y), 0.0))
    return b.finish(cols)


@_quiet
def decode_pose_cov(payloads: list[bytes], t_ns: I64) -> Columns:
    """PoseWithCovarianceStamped -> t_ns, stamp_ns, x_m, y_m, yaw_rad, valid, h_acc_m."""
    return _decode_pose(payloads, t_ns, 344)


@_quiet
def decode_pose(payloads: list[bytes], t_ns: I64) -> Columns:
    """PoseStamped -> t_ns, stamp_ns, x_m, y_m, yaw_rad, valid."""
    return _decode_pose(payloads, t_ns, 56)


@_quiet
def decode_imu(payloads: list[bytes], t_ns: I64) -> Columns:
    """Imu -> t_ns, stamp_ns, ax_mps2, ay_mps2, az_mps2, yaw_rate_rps (body frame)."""
    b = _Batch(payloads, 12)
    p = b.string_end(8)
    q = _align(p, 8)
    b.need(q + 296)
    return b.finish(
        {
            "t_ns": t_ns,
            "stamp_ns": b.stamp_ns(),
            "ax_mps2": b.take_f8(q + 200),
            "ay_mps2": b.take_f8(q + 208),
            "az_mps2": b.take_f8(q + 216),
            "yaw_rate_rps": b.take_f8(q + 120),
        }
    )


#: ROS type -> (decode, the channel it feeds, the channel it feeds when named like truth)
DECODERS: dict[str, tuple[Decode, str, str]] = {
    "sensor_msgs/msg/NavSatFix": (decode_navsatfix, "gnss", "truth"),
    "nav_msgs/msg/Odometry": (decode_odometry, "odometry", "truth"),
    "geometry_msgs/msg/PoseWithCovarianceStamped": (decode_pose_cov, "lidar", "truth"),
    "geometry_msgs/msg/PoseStamped": (decode_pose, "lidar", "truth"),
    "sensor_msgs/msg/Imu": (decode_imu, "_imu", "_imu"),
}


def role_of(ros_type_name: str, topic: str) -> str | None:
    """The channel a ROS 2 topic of this type feeds by default (None: not needed)."""
    entry = DECODERS.get(ros_type_name)
    if entry is None:
        return None
    return entry[2] if is_truth_topic(topic) else entry[1]


def ros2_factory(channel: McapChannel) -> ChannelDecoder | None:
    """The numpy CDR decoder of a ROS 2 channel the audit needs, else None."""
    schema = channel.schema
    if channel.message_encoding != "cdr" or schema is None:
        return None
    if schema.encoding not in ("ros2msg", "ros2idl"):
        return None
    name = ros_type(schema.name)
    entry = DECODERS.get(name)
    if entry is None:
        return None
    role = role_of(name, channel.topic)
    assert role is not None
    return ChannelDecoder(role, entry[0], f"ros2 cdr {name}")


plugin.register_decoder_factory(ros2_factory)
