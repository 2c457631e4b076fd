"""The data model every reader produces: a :class:`DriveLog` of typed column tables.

Time is int64 nanoseconds (``t_ns``), absolute. Positions are metres in one local frame:
1-D along-track ``s_m``, or 2-D ``x_m, y_m`` (ENU). Units live in the column names.

A ``DriveLog`` validates itself on construction: rows are sorted by time, duplicate
timestamps dropped, rows with non-finite required values dropped, and every such repair
counted in :attr:`DriveLog.quality`, so that nothing is lost silently.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Literal, TypeVar, cast

import numpy as np
import numpy.typing as npt

if TYPE_CHECKING:  # pandas is imported only where a DataFrame is made (start-up time)
    import pandas as pd

from erl_audit import plausibility
from erl_audit.errors import ChannelSchemaError, InputError, MissingChannelError
from erl_audit.numbers import count_words

_T = TypeVar("_T")

F64 = npt.NDArray[np.float64]
I64 = npt.NDArray[np.int64]
BoolA = npt.NDArray[np.bool_]
StrA = npt.NDArray[np.str_]

#: Sentinel for an unknown time in int64 nanosecond columns (e.g. a SPaT end time).
NO_TIME: int = int(np.iinfo(np.int64).min)

PHASES: tuple[str, ...] = ("red", "yellow", "green", "dark", "unknown")
MODES: tuple[str, ...] = ("eco", "fallback", "manual")
POSITION_CHANNELS: tuple[str, ...] = ("belief", "gnss", "lidar", "truth")
EXTERNAL_SENSORS: tuple[str, ...] = ("gnss", "lidar")

ColumnKind = Literal["time", "float", "bool", "str", "int"]
Frame = Literal["1d", "2d"]


@dataclass(frozen=True)
class ColumnSpec:
    name: str
    kind: ColumnKind
    required: bool = False


@dataclass(frozen=True)
class ChannelSpec:
    """Columns of one channel; ``position`` channels carry ``s_m`` or ``x_m, y_m``."""

    name: str
    columns: tuple[ColumnSpec, ...]
    position: bool = False

    def column(self, name: str) -> ColumnSpec | None:
        for c in self.columns:
            if c.name == name:
                return c
        return None


def _cols(*specs: tuple[str, ColumnKind, bool]) -> tuple[ColumnSpec, ...]:
    return tuple(ColumnSpec(n, k, r) for n, k, r in specs)


_Spec = tuple[str, ColumnKind, bool]
_POS: tuple[_Spec, ...] = (
    ("s_m", "float", False),
    ("x_m", "float", False),
    ("y_m", "float", False),
)
_GEO: tuple[_Spec, ...] = (("lat_deg", "float", False), ("lon_deg", "float", False))

CHANNELS: dict[str, ChannelSpec] = {
    spec.name: spec
    for spec in (
        ChannelSpec(
            "odometry",
            _cols(
                ("speed_mps", "float", True),
                ("accel_mps2", "float", False),
                ("yaw_rate_rps", "float", False),
                ("x_m", "float", False),
                ("y_m", "float", False),
                ("yaw_rad", "float", False),
            ),
        ),
        ChannelSpec("belief", _cols(*_POS), position=True),
        ChannelSpec(
            "gnss",
            _cols(*_POS, *_GEO, ("valid", "bool", False), ("h_acc_m", "float", False)),
            position=True,
        ),
        ChannelSpec(
            "lidar",
            _cols(*_POS, ("valid", "bool", False), ("score", "float", False)),
            position=True,
        ),
        ChannelSpec(
            "spat",
            _cols(
                ("signal_group", "int", True),
                ("phase", "str", True),
                ("min_end_ns", "time", False),
                ("max_end_ns", "time", False),
                ("likely_end_ns", "time", False),
            ),
        ),
        ChannelSpec("perception", _cols(("phase", "str", True), ("signal_group", "int", False))),
        ChannelSpec(
            "lead",
            _cols(
                ("gap_m", "float", True),
                ("lead_speed_mps", "float", True),
                ("lead_accel_mps2", "float", False),
            ),
        ),
        ChannelSpec(
            "priority",
            _cols(
                ("active", "bool", True),
            ),
        ),
        ChannelSpec("control", _cols(("mode", "str", True), ("accel_cmd_mps2", "float", False))),
        ChannelSpec("truth", _cols(*_POS, *_GEO, ("speed_mps", "float", False)), position=True),
    )
}


class Table:
    """An immutable table of equal-length numpy columns with an int64 ``t_ns`` column."""

    __slots__ = ("_cols", "_derived")

    def __init__(self, columns: Mapping[str, npt.ArrayLike]) -> None:
        cols = {k: np.asarray(v) for k, v in columns.items()}
        lengths = {len(v) for v in cols.values()}
        if len(lengths) > 1:
            raise ChannelSchemaError("?", f"has columns of different lengths {sorted(lengths)}")
        for v in cols.values():
            v.setflags(write=False)
        self._cols = cols
        self._derived: dict[str, Any] = {}

    def derived(self, key: str, make: Callable[[Table], _T]) -> _T:
        """``make(self)``, computed on the first call for ``key`` and kept with the table
        (its columns never change): per-table values that several readers need, such as
        a signal group's green windows, which every approach to that group reads."""
        if key not in self._derived:
            self._derived[key] = make(self)
        return cast(_T, self._derived[key])

    @classmethod
    def from_frame(cls, frame: pd.DataFrame) -> Table:
        return cls({str(c): frame[c].to_numpy() for c in frame.columns})

    @property
    def t_ns(self) -> I64:
        return self._cols["t_ns"]  # type: ignore[return-value,unused-ignore]

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(self._cols)

    def __len__(self) -> int:
        return len(self._cols["t_ns"]) if "t_ns" in self._cols else 0

    def __contains__(self, name: object) -> bool:
        return name in self._cols

    def __getitem__(self, name: str) -> npt.NDArray[np.generic]:
        return self._cols[name]

    def f(self, name: str) -> F64:
        """A float column (raises KeyError when absent)."""
        return self._cols[name]  # type: ignore[return-value,unused-ignore]

    def get(self, name: str) -> npt.NDArray[np.generic] | None:
        return self._cols.get(name)

    def items(self) -> Iterator[tuple[str, npt.NDArray[np.generic]]]:
        return iter(self._cols.items())

    def take(self, index: npt.NDArray[np.intp] | BoolA) -> Table:
        return Table({k: v[index] for k, v in self._cols.items()})

    def with_columns(self, **columns: npt.ArrayLike) -> Table:
        return Table({**self._cols, **columns})

    def to_frame(self) -> pd.DataFrame:
        import pandas as pd

        return pd.DataFrame({k: v for k, v in self._cols.items()})


@dataclass(frozen=True)
class StopBar:
    """A stop bar on the route: its along-track position and the signal group controlling it."""

    s_m: float
    signal_group: int | None = None
    intersection_id: int | None = None
    name: str = ""


@dataclass(frozen=True)
class Route:
    stop_bars: tuple[StopBar, ...] = ()
    #: Optional lane centerline in the local ENU frame, shape (n, 2), metres.
    centerline_xy_m: tuple[tuple[float, float], ...] = ()

    def sorted_bars(self) -> tuple[StopBar, ...]:
        return tuple(sorted(self.stop_bars, key=lambda b: b.s_m))


@dataclass(frozen=True)
class Plan:
    """What the eco planner assumed, when the log records it."""

    green_start_ns: int | None = None
    green_end_ns: int | None = None
    planned_arrival_ns: int | None = None


@dataclass(frozen=True)
class QualityIssue:
    """One repair or loss found while building or reading a log (feeds ``data_quality``)."""

    channel: str
    kind: str  # unsorted | duplicate | non_finite | unknown_value | gap | corruption | skipped
    # | implausible | constant_time | boot_clock | redefined | route_missing | off_route
    count: int
    detail: str
    t_start_ns: int | None = None
    t_end_ns: int | None = None
    severity: str = "minor"


@dataclass(frozen=True)
class LogMeta:
    log_id: str
    vehicle_id: str = ""
    source_path: str = ""
    source_sha256: str = ""
    scenario: str = ""
    variant: str = ""
    route: Route | None = None
    plan: Plan | None = None
    #: channel -> where it came from (topic, CSV file), for the manifest.
    channel_map: Mapping[str, str] = field(default_factory=dict)
    #: WGS84 origin (lat_deg, lon_deg, alt_m) of the local frame, when the log is geographic.
    geo_origin: tuple[float, float, float] | None = None
    #: Anything else worth recording in the manifest (e.g. a 2-D alignment fit).
    extra: Mapping[str, object] = field(default_factory=dict)


class DriveLog:
    """Named channels plus metadata, validated on construction.

    ``channels`` maps a channel name of :data:`CHANNELS` to a mapping of column name to
    array (a :class:`Table`, a dict of arrays or a DataFrame). ``quality`` carries issues a
    reader already found (damaged chunks, skipped messages); the log adds its own repairs.
    """

    def __init__(
        self,
        channels: Mapping[str, Table | Mapping[str, npt.ArrayLike] | pd.DataFrame],
        meta: LogMeta,
        quality: tuple[QualityIssue, ...] = (),
    ) -> None:
        self.meta = meta
        issues = list(quality)
        tables: dict[str, Table] = {}
        for name, raw in channels.items():
            spec = CHANNELS.get(name)
            if spec is None:
                raise ChannelSchemaError(
                    name, f"is not a channel of the data model (known: {', '.join(CHANNELS)})"
                )
            table = _validate(spec, _as_columns(raw), issues)
            if len(table):
                tables[name] = table
            else:
                issues.append(_empty_issue(name))
        tables = _drop_time_outliers(tables, issues)
        if "odometry" not in tables and "belief" not in tables:
            raise MissingChannelError(meta.log_id, "neither an odometry nor a belief channel")
        frames = {_frame_of(n, t) for n, t in tables.items() if CHANNELS[n].position}
        if len(frames) > 1:
            raise InputError(
                f"Log {meta.log_id!r} mixes 1-D (s_m) and 2-D (x_m, y_m) positions; "
                "give every position channel in one frame (a route projects 2-D onto 1-D)."
            )
        self.frame: Frame = frames.pop() if frames else "1d"
        start = min(int(t.t_ns[0]) for t in tables.values())
        if plausibility.boot_clock(start):
            issues.append(
                QualityIssue(
                    "*",
                    "boot_clock",
                    1,
                    f"the timestamps start at t_ns {start}, before the year 2000: a boot clock, "
                    "not wall time (times are shown as seconds from the log start)",
                    severity="info",
                )
            )
        self.channels: dict[str, Table] = tables
        self.quality: tuple[QualityIssue, ...] = tuple(issues)

    def has(self, name: str) -> bool:
        return name in self.channels

    def __getitem__(self, name: str) -> Table:
        return self.channels[name]

    def get(self, name: str) -> Table | None:
        return self.channels.get(name)

    @property
    def start_ns(self) -> int:
        """The earliest timestamp among the channels read (the origin of displayed seconds)."""
        return int(min(int(t.t_ns[0]) for t in self.channels.values()))

    @property
    def end_ns(self) -> int:
        return int(max(int(t.t_ns[-1]) for t in self.channels.values()))

    @property
    def message_count(self) -> int:
        return sum(len(t) for t in self.channels.values())

    def stop_bars(self) -> tuple[StopBar, ...]:
        if self.meta.route is None or self.frame == "2d":
            return ()
        return self.meta.route.sorted_bars()


#: Timestamps beyond ±2^62 ns (about 146 years either side of 1970) are implausible in any
#: log (and leave no headroom for t + duration in int64): dropped and counted.
MAX_PLAUSIBLE_NS: int = 1 << 62
#: Timestamps further than this from every other sample of the log split it into clusters
#: (together with 1000 x its median sample step, whichever is larger).
OUTLIER_GAP_NS: int = 3600 * 1_000_000_000
#: A cluster holding fewer samples than this share of the largest one is implausible (a
#: clock glitch, a stamp far in the future) and dropped.
OUTLIER_SHARE: float = 0.1


def _drop_time_outliers(tables: dict[str, Table], issues: list[QualityIssue]) -> dict[str, Table]:
    """Drop samples whose timestamps are implausible, counted per channel.

    A timestamp beyond ±MAX_PLAUSIBLE_NS is. Then all the log's timestamps, merged and
    sorted, are split where consecutive ones are more than ``max(OUTLIER_GAP_NS, 1000 x
    the median step)`` apart: the largest cluster is the log, and a cluster holding fewer
    than ``OUTLIER_SHARE`` times its samples is implausible (it would stretch the tick
    grid over the gap: one odometry stamp at int64 max asks for 10^11 ticks). Larger
    clusters are kept (the tick budget of the monitor decides).
    """
    if not tables:
        return tables
    t_all = np.sort(np.concatenate([t.t_ns for t in tables.values()]), kind="stable")  # merges runs
    t_all = t_all[(t_all >= -MAX_PLAUSIBLE_NS) & (t_all <= MAX_PLAUSIBLE_NS)]
    lo = t_all[:1]
    hi = t_all[-1:]
    limit = float(OUTLIER_GAP_NS)
    if len(t_all) >= 2:
        steps = np.diff(t_all)  # within ±2^62: no overflow
        moving = steps[steps > 0]
        if len(moving):
            limit = max(limit, 1000.0 * float(np.median(moving)))
        cuts = np.flatnonzero(steps > limit)
        starts = np.concatenate([[0], cuts + 1])
        ends = np.concatenate([cuts, [len(t_all) - 1]])
        sizes = ends - starts + 1
        kept = sizes >= OUTLIER_SHARE * sizes.max()
        lo, hi = t_all[starts[kept]], t_all[ends[kept]]
    out: dict[str, Table] = {}
    for name, table in tables.items():
        t = table.t_ns
        i = np.searchsorted(lo, t, side="right") - 1
        keep = (i >= 0) & (t <= hi[np.clip(i, 0, None)]) if len(lo) else np.zeros(len(t), bool)
        n_bad = int(len(t) - keep.sum())
        if n_bad:
            bad = t[~keep]
            issues.append(
                QualityIssue(
                    name,
                    "implausible_time",
                    n_bad,
                    f"{count_words(n_bad, 'sample')} with implausible timestamps (t_ns {int(bad.min())} to "
                    f"{int(bad.max())}: beyond ±2^62 ns, or over {limit / 1e9:g} s away from "
                    "the rest of the log) dropped",
                    severity="major",
                )
            )
            table = table.take(keep)
        if len(table):
            out[name] = table
        else:
            issues.append(_empty_issue(name))
    return out


def _empty_issue(name: str) -> QualityIssue:
    return QualityIssue(name, "empty", 0, f"channel {name!r} has no usable rows")


def _as_columns(raw: Table | Mapping[str, npt.ArrayLike] | pd.DataFrame) -> dict[str, np.ndarray]:
    if isinstance(raw, Table):
        return {k: np.asarray(v) for k, v in raw.items()}
    if isinstance(raw, Mapping):
        return {k: np.asarray(v) for k, v in raw.items()}
    # a pandas DataFrame (not a Mapping; pandas itself is not imported here)
    return {str(c): raw[c].to_numpy() for c in raw.columns}


def _frame_of(name: str, table: Table) -> Frame:
    return "1d" if "s_m" in table else "2d"


def _coerce(spec: ChannelSpec, col: ColumnSpec, values: np.ndarray) -> np.ndarray:
    try:
        if col.kind == "time":
            if values.dtype.kind == "f":
                out = np.full(values.shape, NO_TIME, dtype=np.int64)
                ok = np.isfinite(values)
                out[ok] = np.round(values[ok]).astype(np.int64)
                return out
            return values.astype(np.int64)
        if col.kind == "float":
            return values.astype(np.float64)
        if col.kind == "int":
            return values.astype(np.int64)
        if col.kind == "bool":
            if values.dtype.kind in "USO":
                low = np.char.lower(values.astype(str))
                return np.isin(low, ("1", "true", "yes", "t", "y"))
            if values.dtype.kind == "f":  # NaN is "not known to be valid"
                return np.asarray(np.nan_to_num(values, nan=0.0) != 0)
            return values.astype(bool)
        return np.char.lower(np.char.strip(values.astype(str)))
    except (ValueError, TypeError) as err:
        raise ChannelSchemaError(
            spec.name, f"column {col.name!r} cannot be read as {col.kind} ({err})"
        ) from None


#: No quantity of the data model (metres, m/s, m/s², degrees, metres of accuracy) is
#: plausibly larger in magnitude: a value beyond it is garbage (1e300 m/s would overflow
#: the stopping distance u²), treated as non-finite and counted.
MAX_MAGNITUDE = 1e9


def _implausible_magnitudes(
    spec: ChannelSpec, out: dict[str, np.ndarray], issues: list[QualityIssue]
) -> None:
    """Set finite float values beyond ±MAX_MAGNITUDE to NaN (then repaired like any
    non-finite value: a required one drops its row), counted per column."""
    for c in spec.columns:
        if c.kind == "float" and c.name in out:
            v = out[c.name]
            huge = np.isfinite(v) & (np.abs(v) > MAX_MAGNITUDE)  # inf: repaired below
            if huge.any():
                k = int(huge.sum())
                issues.append(
                    QualityIssue(
                        spec.name,
                        "implausible_value",
                        k,
                        f"{count_words(k, c.name + ' value')} beyond ±{MAX_MAGNITUDE:g} treated as non-finite",
                        severity="major",
                    )
                )
                out[c.name] = np.where(huge, np.nan, v)


def _issue_adder(channel: str, issues: list[QualityIssue]) -> plausibility.AddIssue:
    def add(kind: str, count: int, detail: str, a: int | None, b: int | None, sev: str) -> None:
        issues.append(QualityIssue(channel, kind, count, detail, a, b, sev))

    return add


def _validate(spec: ChannelSpec, cols: dict[str, np.ndarray], issues: list[QualityIssue]) -> Table:
    name = spec.name
    if "t_ns" not in cols:
        raise ChannelSchemaError(name, "has no t_ns column")
    lengths = {len(v) for v in cols.values()}
    if len(lengths) > 1:
        raise ChannelSchemaError(name, f"has columns of different lengths {sorted(lengths)}")
    missing = [c.name for c in spec.columns if c.required and c.name not in cols]
    if missing:
        raise ChannelSchemaError(name, f"lacks the required column(s) {', '.join(missing)}")
    if spec.position and "s_m" not in cols and not ("x_m" in cols and "y_m" in cols):
        raise ChannelSchemaError(
            name, "has no position: give s_m (along-track) or x_m and y_m (local ENU)"
        )
    t_raw = cols["t_ns"]
    if t_raw.dtype.kind == "f":
        bad_t = ~np.isfinite(t_raw)
        t_raw = np.where(bad_t, 0, t_raw)
    else:
        bad_t = np.zeros(len(t_raw), dtype=bool)
    try:
        t = t_raw.astype(np.int64)
    except (ValueError, TypeError):
        raise ChannelSchemaError(
            name, "has a t_ns column that is not integer nanoseconds"
        ) from None
    out: dict[str, np.ndarray] = {"t_ns": t}
    for c in spec.columns:
        if c.name in cols:
            out[c.name] = _coerce(spec, c, cols[c.name])
    _implausible_magnitudes(spec, out, issues)
    # drop rows whose required (or position) numbers are non-finite
    keep = ~bad_t
    pos_cols = ("s_m",) if "s_m" in out else ("x_m", "y_m") if spec.position else ()
    for cname in (*[c.name for c in spec.columns if c.required and c.kind == "float"], *pos_cols):
        if cname in out:
            keep &= np.isfinite(out[cname])
    n_bad = int(len(t) - keep.sum())
    if n_bad:
        issues.append(
            QualityIssue(
                name,
                "non_finite",
                n_bad,
                f"{count_words(n_bad, 'row')} with non-finite values dropped",
            )
        )
        out = {k: v[keep] for k, v in out.items()}
    for c in spec.columns:  # optional floats: inf is garbage, NaN means "not given"
        if c.kind == "float" and not c.required and c.name in out:
            v = out[c.name]
            inf = np.isinf(v)
            if inf.any():
                issues.append(
                    QualityIssue(
                        name,
                        "non_finite",
                        int(inf.sum()),
                        f"{int(inf.sum())} infinite {c.name} set to NaN",
                    )
                )
                out[c.name] = np.where(inf, np.nan, v)
    for col, allowed, fallback, what in (
        ("phase", PHASES, "unknown", "phase"),
        ("mode", MODES, "manual", "control mode"),
    ):
        if col in out:
            unknown = ~np.isin(out[col], allowed)
            if unknown.any():
                k = int(unknown.sum())
                issues.append(
                    QualityIssue(
                        name,
                        "unknown_value",
                        k,
                        f"{count_words(k, what + ' value')} not in {allowed} read as {fallback!r}",
                    )
                )
                out[col] = np.where(unknown, fallback, out[col])
    out = plausibility.check_channel(name, out, _issue_adder(name, issues), position=spec.position)
    t = out["t_ns"]
    backwards = int(np.count_nonzero(np.diff(t) < 0))
    if backwards:
        order = np.argsort(t, kind="stable")
        out = {k: v[order] for k, v in out.items()}
        issues.append(
            QualityIssue(
                name,
                "unsorted",
                backwards,
                f"{count_words(backwards, 'backwards timestamp step')}; rows sorted",
            )
        )
    t = out["t_ns"]
    plausibility.check_times(
        name,
        t,
        _issue_adder(name, issues),
        spat_unique_groups=len(np.unique(out["signal_group"])) if name == "spat" else 1,
        speed=out["speed_mps"] if name == "odometry" else None,
    )
    # SPaT carries one row per signal group per message: duplicates are per (t, group)
    if name == "spat":
        key = np.stack([t, out["signal_group"]], axis=1)
        _, first = np.unique(key, axis=0, return_index=True)
        dup_keep = np.zeros(len(t), dtype=bool)
        dup_keep[first] = True
    else:
        dup_keep = np.ones(len(t), dtype=bool)
        dup_keep[1:] = t[1:] != t[:-1]
    n_dup = int(len(t) - dup_keep.sum())
    if n_dup:
        issues.append(
            QualityIssue(
                name,
                "duplicate",
                n_dup,
                f"{count_words(n_dup, 'duplicate timestamp')} dropped (first kept)",
            )
        )
        out = {k: v[dup_keep] for k, v in out.items()}
    return Table(out)
