"""A tiny dependency-free (numpy only) SVG plotting module for the HTML reports.

Figures are plain SVG strings, meant to be inlined in a self-contained HTML page: no
scripts, no external fonts or images. Markup is only ever built here, by the drawing
methods, and every piece of text or attribute that goes into it passes through :func:`esc`:
there is no way to add raw markup, so strings from a log can never become markup. Text
labels are placed at render time so that no two overlap (:func:`place_labels`).

Long series are decimated before drawing (:func:`decimate_minmax`: min and max per
bucket, in time order, so spikes survive) to at most ``max_points`` points per polyline.
NaN breaks a line (a gap); :func:`break_gaps` inserts NaN where a time series pauses.
"""

from __future__ import annotations

import html
import math
import re
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from erl_audit.wording import fmt_num

F64 = npt.NDArray[np.float64]
BoolA = npt.NDArray[np.bool_]

#: the one ``<style>`` of every figure (allowed by its hash in the pages' CSP)
SVG_STYLE = (
    ".tick{font-size:13px;fill:#000}.axl{font-size:14px;fill:#000}"
    ".leg{font-size:13px;fill:#000}.lbl{font-size:12.5px;fill:#000;"
    "paint-order:stroke;stroke:#fff;stroke-width:3px;stroke-linejoin:round}"
    ".ttl{font-size:15px;font-weight:bold;fill:#000}"
)

#: the default cap of points per drawn polyline
MAX_POINTS = 2000
FONT = "DejaVu Sans, Liberation Sans, Arial, Helvetica, sans-serif"


def esc(text: object) -> str:
    """Escape any value for SVG text content or a quoted attribute."""
    return html.escape(str(text), quote=True)


def _num(v: float) -> str:
    """A compact coordinate (one decimal, no trailing .0)."""
    s = f"{v:.1f}"
    return s[:-2] if s.endswith(".0") else s


_TRAILING_ZERO = re.compile(r"\.0(?!\d)")  # a one-decimal number's ".0" (never before a digit)


def _moves(cmd: Sequence[str], x: F64, y: F64) -> str:
    """``"".join(f"{c}{_num(a)} {_num(b)}")`` over the points (command, x, y), formatted in
    one ``%`` call: a 1-hour report draws ~330,000 coordinates."""
    n = len(cmd)
    args = np.empty((n, 3), dtype=object)
    args[:, 0], args[:, 1], args[:, 2] = cmd, x, y
    return _TRAILING_ZERO.sub("", ("%s%.1f %.1f" * n) % tuple(args.ravel().tolist()))


# --------------------------------------------------------------------------- data helpers


def break_gaps(x: npt.ArrayLike, y: npt.ArrayLike, max_step: float) -> tuple[F64, F64]:
    """Insert a NaN point wherever consecutive ``x`` are more than ``max_step`` apart."""
    xa = np.asarray(x, dtype=np.float64)
    ya = np.asarray(y, dtype=np.float64)
    if len(xa) < 2:
        return xa, ya
    where = np.flatnonzero(np.diff(xa) > max_step) + 1
    if not len(where):
        return xa, ya
    mid = (xa[where - 1] + xa[where]) / 2.0
    return np.insert(xa, where, mid), np.insert(ya, where, np.nan)


def decimate_minmax(
    x: npt.ArrayLike, y: npt.ArrayLike, max_points: int = MAX_POINTS
) -> tuple[F64, F64]:
    """At most ``max_points`` points: per bucket of consecutive samples, its min and its
    max (in their original order). A bucket that is all NaN stays a NaN (a gap)."""
    xa = np.asarray(x, dtype=np.float64)
    ya = np.asarray(y, dtype=np.float64)
    n = len(xa)
    if n <= max_points:
        return xa, ya
    nb = max(1, max_points // 2)
    bs = math.ceil(n / nb)
    nb = math.ceil(n / bs)
    pad = nb * bs - n
    xp = np.concatenate([xa, np.full(pad, xa[-1])]).reshape(nb, bs)
    yp = np.concatenate([ya, np.full(pad, np.nan)]).reshape(nb, bs)
    nan = np.isnan(yp)
    imin = np.where(nan, np.inf, yp).argmin(axis=1)
    imax = np.where(nan, -np.inf, yp).argmax(axis=1)
    first = np.minimum(imin, imax)
    second = np.maximum(imin, imax)
    rows = np.arange(nb)
    empty = nan.all(axis=1)
    x_out = np.empty(2 * nb)
    y_out = np.empty(2 * nb)
    x_out[0::2] = xp[rows, first]
    x_out[1::2] = xp[rows, second]
    y_out[0::2] = np.where(empty, np.nan, yp[rows, first])
    y_out[1::2] = np.where(empty, np.nan, yp[rows, second])
    return x_out, y_out


def decimate_max(
    x: npt.ArrayLike, ys: Sequence[npt.ArrayLike], max_points: int
) -> tuple[F64, list[F64]]:
    """Bucket maxima of several series (for stacked areas: the order of cumulative sums is
    kept because max is monotone)."""
    xa = np.asarray(x, dtype=np.float64)
    arrs = [np.asarray(v, dtype=np.float64) for v in ys]
    n = len(xa)
    if n <= max_points:
        return xa, arrs
    bs = math.ceil(n / max_points)
    nb = math.ceil(n / bs)
    pad = nb * bs - n
    xp = np.concatenate([xa, np.full(pad, xa[-1])]).reshape(nb, bs)
    out = []
    for a in arrs:
        ap = np.concatenate([a, np.full(pad, np.nan)]).reshape(nb, bs)
        out.append(np.fmax.reduce(ap, axis=1))
    return xp[:, 0].copy(), out


def stride(n: int, max_points: int) -> npt.NDArray[np.intp]:
    """Indices of at most ``max_points`` evenly spread samples (first and last kept)."""
    if n <= max_points:
        return np.arange(n)
    return np.unique(np.linspace(0, n - 1, max_points).round().astype(np.intp))


def mask_runs(
    x: npt.ArrayLike, mask: npt.ArrayLike, min_gap: float = 0.0
) -> list[tuple[float, float]]:
    """Intervals ``[x_start, x_end]`` where ``mask`` holds (each sample covers up to the
    next one); runs separated by less than ``min_gap`` are merged."""
    xa = np.asarray(x, dtype=np.float64)
    m = np.asarray(mask, dtype=bool)
    if not len(xa) or not m.any():
        return []
    step = float(np.median(np.diff(xa))) if len(xa) > 1 else 0.0
    edges = np.diff(np.concatenate([[0], m.view(np.int8), [0]]))
    starts = np.flatnonzero(edges == 1)
    stops = np.flatnonzero(edges == -1)  # exclusive index
    xs = xa[starts]
    xe = np.where(stops < len(xa), xa[np.minimum(stops, len(xa) - 1)], xa[-1] + step)
    if min_gap > 0 and len(xs) > 1:
        keep = (xs[1:] - xe[:-1]) >= min_gap
        xs = np.concatenate([xs[:1], xs[1:][keep]])
        xe = np.concatenate([xe[:-1][keep], xe[-1:]])
    return list(zip(xs.tolist(), xe.tolist(), strict=True))


def _runs(mask: BoolA) -> list[tuple[int, int]]:
    """Index ranges ``[a, b)`` where ``mask`` holds."""
    edges = np.diff(np.concatenate([[0], np.asarray(mask, dtype=np.int8), [0]]))
    return list(
        zip(np.flatnonzero(edges == 1).tolist(), np.flatnonzero(edges == -1).tolist(), strict=True)
    )


def nice_ticks(lo: float, hi: float, target: int = 6) -> list[float]:
    """Round tick values (1, 2, 5 × 10^k) covering [lo, hi]."""
    if not (math.isfinite(lo) and math.isfinite(hi)) or hi <= lo:
        return [lo] if math.isfinite(lo) else []
    raw = (hi - lo) / max(target, 1)
    mag = 10 ** math.floor(math.log10(raw))
    step = next(m * mag for m in (1, 2, 2.5, 5, 10) if m * mag >= raw)
    first = math.ceil(lo / step - 1e-9) * step
    ticks = []
    v = first
    while v <= hi + step * 1e-9:
        ticks.append(0.0 if abs(v) < step * 1e-9 else round(v, 10))
        v += step
    return ticks


def tick_decimals(ticks: Sequence[float]) -> int:
    """The fewest decimals that show every tick exactly (0.25 needs two, not "0.2")."""
    vals = [float(t) for t in ticks if math.isfinite(t)]
    step = abs(vals[1] - vals[0]) if len(vals) > 1 else 1.0
    tol = 1e-9 * max(step, 1e-12)
    for d in range(0, 10):
        if all(abs(float(f"{v:.{d}f}") - v) <= tol for v in vals):
            return d
    return 10


def tick_label(v: float, ticks: Sequence[float]) -> str:
    """``v`` with the decimals of :func:`tick_decimals` over all the axis' ticks, through the
    wording engine's formatter (so a tick reads like every other number: "−5", never "-0")."""
    return fmt_num(v, tick_decimals(ticks))


def finite_range(
    *arrays: npt.ArrayLike, pad: float = 0.05, include: Sequence[float] = ()
) -> tuple[float, float]:
    """The [min, max] of the finite values (plus ``include``), padded by a fraction."""
    vals = [np.asarray(a, dtype=np.float64).ravel() for a in arrays]
    vals.append(np.asarray(list(include), dtype=np.float64))
    allv = np.concatenate(vals) if vals else np.zeros(0)
    allv = allv[np.isfinite(allv)]
    if not len(allv):
        return 0.0, 1.0
    lo, hi = float(allv.min()), float(allv.max())
    if hi - lo < 1e-9:
        lo, hi = lo - 1.0, hi + 1.0
    span = hi - lo
    return lo - pad * span, hi + pad * span


# --------------------------------------------------------------------------- text boxes

_NARROW = set("il.,:;'|!()[]{}ftrj ·")
_WIDE = set("mwMW@%—")


def text_width(text: str, size: float = 12.5) -> float:
    """A generous estimate of the rendered width of ``text`` in DejaVu Sans at ``size`` px
    (labels are placed by it so that they never overlap)."""
    em = 0.0
    for ch in text:
        if ch in _NARROW:
            em += 0.36
        elif ch in _WIDE:
            em += 0.92
        elif ch.isupper() or ch.isdigit():
            em += 0.68
        else:
            em += 0.6
    return em * size


@dataclass
class _Label:
    """A text label in the front layer, placed at render time clear of the others."""

    x: float
    y: float
    text: str
    anchor: str = "start"
    css_class: str = "lbl"
    size: float = 12.5
    #: fixed labels are never moved (finding strip names); others may shift up or down
    fixed: bool = False
    #: (low, high) pixel range the baseline may move in
    y_range: tuple[float, float] = (-math.inf, math.inf)

    def box(self, y: float | None = None) -> tuple[float, float, float, float]:
        x0, x1 = self.x_extent()
        yy = self.y if y is None else y
        return (x0, yy - 0.8 * self.size - 1, x1, yy + 0.25 * self.size + 1)

    def x_extent(self) -> tuple[float, float]:
        """(left, right) of the label's box: its estimated width and a pixel either side."""
        w = text_width(self.text, self.size)
        x0 = self.x - (w if self.anchor == "end" else w / 2 if self.anchor == "middle" else 0)
        return x0 - 1, x0 + w + 1


def _hits(a: tuple[float, float, float, float], b: tuple[float, float, float, float]) -> bool:
    """Whether boxes ``a`` and ``b`` overlap (their interiors meet): the test
    :func:`place_labels` makes, there on arrays of boxes."""
    return a[0] < b[2] and b[0] < a[2] and a[1] < b[3] and b[1] < a[3]


#: baseline offsets a movable label tries, nearest first
_STEPS = np.array([0.0] + [d * k for k in range(1, 12) for d in (15.0, -15.0)])


def place_labels(
    labels: Sequence[_Label], keep_out: Sequence[tuple[float, float, float, float]] = ()
) -> list[tuple[_Label, float]]:
    """Each label with the baseline it is drawn at: fixed labels where they are, the
    others at the nearest offset (±15 px steps) at which their box meets no other box
    (boxes overlap when their interiors do; the candidate offsets of a label are tested
    against all boxes placed before it at once)."""
    placed = np.empty((len(keep_out) + len(labels), 4))
    n = len(keep_out)
    if n:
        placed[:n] = keep_out
    out: list[tuple[_Label, float]] = []
    for lab in sorted(labels, key=lambda lb: not lb.fixed):
        x0, x1 = lab.x_extent()
        y = lab.y
        if not lab.fixed:
            lo, hi = lab.y_range
            ys = lab.y + _STEPS
            ys = ys[(lo <= ys) & (ys <= hi)]
            if len(ys):
                b = placed[:n]
                near = b[(x0 < b[:, 2]) & (b[:, 0] < x1)]  # boxes the label's columns meet
                top = ys - 0.8 * lab.size - 1
                bottom = ys + 0.25 * lab.size + 1
                hit = (top[:, None] < near[:, 3]) & (near[:, 1] < bottom[:, None])
                free = ~hit.any(axis=1)
                y = float(ys[int(np.argmax(free))] if free.any() else ys[0])
        placed[n] = (x0, y - 0.8 * lab.size - 1, x1, y + 0.25 * lab.size + 1)
        n += 1
        out.append((lab, y))
    return out


# --------------------------------------------------------------------------- styles


@dataclass(frozen=True)
class Style:
    """A line style that stays distinguishable in black and white (dash + width)."""

    stroke: str = "#000000"
    width: float = 1.6
    dash: str = ""
    opacity: float = 1.0

    def attrs(self) -> str:
        out = f'fill="none" stroke="{esc(self.stroke)}" stroke-width="{self.width:g}"'
        if self.dash:
            out += f' stroke-dasharray="{esc(self.dash)}"'
        if self.opacity < 1:
            out += f' stroke-opacity="{self.opacity:g}"'
        return out + ' stroke-linejoin="round"'


@dataclass(frozen=True)
class LegendItem:
    label: str
    kind: str  # line | area | marker | band
    style: Style = Style()
    fill: str = "#cccccc"
    pattern: str = ""  # id of a fill pattern, for areas


#: dark-to-light sequential palette (readable in grey scale): index 0 = low trust
TRUST_PALETTE: tuple[str, ...] = ("#3b0f70", "#8c2981", "#de4968", "#fe9f6d", "#fcdf8a")


# --------------------------------------------------------------------------- the axes


class Axes:
    """One plot area with linear x and y scales, drawn into an SVG string.

    ``x_domain`` may be given high-to-low for a reversed axis.
    """

    def __init__(
        self,
        *,
        x_domain: tuple[float, float],
        y_domain: tuple[float, float],
        title: str = "",
        x_label: str = "",
        y_label: str = "",
        width: int = 800,
        height: int = 300,
        margin: tuple[int, int, int, int] = (44, 20, 52, 70),  # top right bottom left
        svg_id: str = "",
        x_title: str = "",
        y_ticks: Sequence[float] | None = None,
        y_tick_labels: Sequence[str] | None = None,
        grid: bool = True,
    ) -> None:
        self.width, self.height = width, height
        self.mt, self.mr, self.mb, self.ml = margin
        self.x0, self.x1 = x_domain
        self.y0, self.y1 = y_domain
        self.title, self.x_label, self.y_label = title, x_label, y_label
        self.x_title = x_title
        self.svg_id = svg_id
        self.y_ticks_fixed = y_ticks
        self.y_tick_labels = y_tick_labels
        self.grid = grid
        self._defs: list[str] = []
        self._back: list[str] = []
        self._body: list[str] = []
        self._front: list[str] = []
        self._labels: list[_Label] = []
        self.legend: list[LegendItem] = []

    # geometry
    @property
    def left(self) -> float:
        return float(self.ml)

    @property
    def right(self) -> float:
        return float(self.width - self.mr)

    @property
    def top(self) -> float:
        return float(self.mt)

    @property
    def bottom(self) -> float:
        return float(self.height - self.mb)

    def sx(self, x: npt.ArrayLike) -> F64:
        xa = np.asarray(x, dtype=np.float64)
        span = (self.x1 - self.x0) or 1.0
        return self.left + (xa - self.x0) / span * (self.right - self.left)

    def sy(self, y: npt.ArrayLike) -> F64:
        ya = np.asarray(y, dtype=np.float64)
        span = (self.y1 - self.y0) or 1.0
        return self.bottom - (ya - self.y0) / span * (self.bottom - self.top)

    def px_per_x(self) -> float:
        return abs((self.right - self.left) / ((self.x1 - self.x0) or 1.0))

    def _clip_y(self, py: F64) -> F64:
        return np.clip(py, self.top - 2, self.bottom + 2)

    # primitives
    def _path_d(self, px: F64, py: F64) -> str:
        """An SVG path ``d``; NaN breaks the line into separate runs."""
        ok = np.isfinite(px) & np.isfinite(py)
        if not ok.any():
            return ""
        starts = ok & ~np.concatenate([[False], ok[:-1]])
        idx = np.flatnonzero(ok)
        return _moves(np.where(starts[idx], "M", "L").tolist(), px[idx], py[idx])

    def line(
        self,
        x: npt.ArrayLike,
        y: npt.ArrayLike,
        style: Style = Style(),
        *,
        label: str = "",
        max_points: int = MAX_POINTS,
        css_class: str = "",
        clip: bool = True,
    ) -> None:
        xd, yd = decimate_minmax(x, y, max_points)
        py = self.sy(yd)
        d = self._path_d(self.sx(xd), self._clip_y(py) if clip else py)
        if not d:
            return
        cls = f' class="{esc(css_class)}"' if css_class else ""
        self._body.append(f'<path{cls} d="{d}" {style.attrs()}/>')
        if label:
            self.legend.append(LegendItem(label, "line", style))

    def dots(
        self,
        x: npt.ArrayLike,
        y: npt.ArrayLike,
        *,
        fill: str = "#000000",
        r: float = 1.6,
        label: str = "",
        max_points: int = MAX_POINTS,
    ) -> None:
        """Small square dots (one path: cheap even for thousands of samples)."""
        xa = np.asarray(x, dtype=np.float64)
        ya = np.asarray(y, dtype=np.float64)
        keep = stride(len(xa), max_points)
        px, py = self.sx(xa[keep]), self.sy(ya[keep])
        ok = np.isfinite(px) & np.isfinite(py) & (py >= self.top) & (py <= self.bottom)
        if not ok.any():
            return
        w = _num(2 * r)
        d = "".join(
            f"M{_num(a - r)} {_num(b - r)}h{w}v{w}h-{w}z"
            for a, b in zip(px[ok].tolist(), py[ok].tolist(), strict=True)
        )
        self._body.append(f'<path d="{d}" fill="{esc(fill)}" stroke="none"/>')
        if label:
            self.legend.append(LegendItem(label, "marker", fill=fill))

    def hline(self, y: float, style: Style, *, label: str = "", text: str = "") -> None:
        if not math.isfinite(y) or not (min(self.y0, self.y1) <= y <= max(self.y0, self.y1)):
            return
        py = _num(float(self.sy(y)))
        self._body.append(f'<path d="M{_num(self.left)} {py}H{_num(self.right)}" {style.attrs()}/>')
        if text:
            y = float(py) - 5
            if y - 12 < self.top + 2:  # never on the frame: below the line instead
                y = float(py) + 15
            self.label(self.right - 5, y, text, anchor="end")
        if label:
            self.legend.append(LegendItem(label, "line", style))

    def vline(self, x: float, style: Style, *, text: str = "", label: str = "") -> None:
        if not math.isfinite(x) or not (min(self.x0, self.x1) <= x <= max(self.x0, self.x1)):
            return
        px = _num(float(self.sx(x)))
        self._body.append(f'<path d="M{px} {_num(self.top)}V{_num(self.bottom)}" {style.attrs()}/>')
        if text:
            fits = float(px) + 4 + text_width(text) <= self.right - 2
            x, anchor = (float(px) + 4, "start") if fits else (float(px) - 4, "end")
            self.label(x, self.top + 15, text, anchor=anchor)
        if label:
            self.legend.append(LegendItem(label, "line", style))

    def vbands(
        self,
        intervals: Sequence[tuple[float, float]],
        *,
        fill: str = "#bbbbbb",
        opacity: float = 0.45,
        label: str = "",
        y_range: tuple[float, float] | None = None,
        pattern: str = "",
    ) -> None:
        """Shaded vertical bands (one path for all of them)."""
        if not intervals:
            return
        top, bottom = self.top, self.bottom
        if y_range is not None:
            a, b = self.sy(np.array(y_range))
            top, bottom = float(min(a, b)), float(max(a, b))
        lo_x, hi_x = min(self.x0, self.x1), max(self.x0, self.x1)
        parts = []
        for a, b in intervals:
            a, b = max(a, lo_x), min(b, hi_x)
            if b < a:
                continue
            pa, pb = float(self.sx(a)), float(self.sx(b))
            pa, pb = min(pa, pb), max(pa, pb)
            w = max(pb - pa, 1.0)
            parts.append(f"M{_num(pa)} {_num(top)}h{_num(w)}V{_num(bottom)}h-{_num(w)}z")
        if not parts:
            return
        paint = f"url(#{esc(self._pid(pattern))})" if pattern else esc(fill)
        self._back.append(
            f'<path d="{"".join(parts)}" fill="{paint}" fill-opacity="{opacity:g}" stroke="none"/>'
        )
        if label:
            self.legend.append(LegendItem(label, "band", fill=fill, pattern=pattern))

    def _pid(self, name: str) -> str:
        return f"{self.svg_id}-{name}" if self.svg_id else name

    def pattern(self, name: str, color: str, kind: str) -> None:
        """Define a fill pattern: ``hatch`` (diagonal), ``dots``, ``cross`` or ``solid``."""
        pid = esc(self._pid(name))
        c = esc(color)
        if kind == "hatch":
            inner = (
                f'<rect width="8" height="8" fill="{c}" fill-opacity="0.35"/>'
                f'<path d="M-2 2L2 -2M0 8L8 0M6 10L10 6" stroke="{c}" stroke-width="1.6"/>'
            )
        elif kind == "dots":
            inner = (
                f'<rect width="8" height="8" fill="{c}" fill-opacity="0.30"/>'
                f'<circle cx="4" cy="4" r="1.6" fill="{c}"/>'
            )
        elif kind == "cross":
            inner = (
                f'<rect width="8" height="8" fill="{c}" fill-opacity="0.25"/>'
                f'<path d="M0 4H8M4 0V8" stroke="{c}" stroke-width="1.2"/>'
            )
        else:
            inner = f'<rect width="8" height="8" fill="{c}" fill-opacity="0.55"/>'
        self._defs.append(
            f'<pattern id="{pid}" width="8" height="8" patternUnits="userSpaceOnUse">{inner}</pattern>'
        )

    def stacked_area(
        self,
        x: npt.ArrayLike,
        ys: Sequence[npt.ArrayLike],
        fills: Sequence[str],
        labels: Sequence[str],
        patterns: Sequence[str] = (),
        max_points: int = MAX_POINTS,
    ) -> None:
        """Layers stacked in order; a layer is painted only where its value is non-zero
        (a layer that is 0 throughout gets no paint, its legend entry says so)."""
        arrs = [np.nan_to_num(np.asarray(v, dtype=np.float64), nan=0.0) for v in ys]
        if not arrs:
            return
        cum = np.cumsum(np.vstack(arrs), axis=0)
        nonzero = [(a > 0).astype(np.float64) for a in arrs]
        xd, dec = decimate_max(x, [*cum, *nonzero], max_points)
        cd, nz = dec[: len(arrs)], dec[len(arrs) :]
        px = self.sx(xd)
        lower = np.zeros_like(xd)
        for i, upper in enumerate(cd):
            pat = patterns[i] if i < len(patterns) else ""
            on = np.nan_to_num(nz[i]) > 0
            pu = self._clip_y(self.sy(upper))
            pl = self._clip_y(self.sy(lower))
            paint = f"url(#{esc(self._pid(pat))})" if pat else esc(fills[i])
            parts = []
            for a, b in _runs(on):
                # a run of buckets covers up to the next bucket's start
                b1 = min(b + 1, len(xd))
                xs = np.concatenate([px[a:b1], px[a:b1][::-1]])
                ysv = np.concatenate([pu[a:b1], pl[a:b1][::-1]])
                parts.append(self._path_d(xs, ysv) + "z")
            if parts:
                self._body.append(
                    f'<path d="{"".join(parts)}" fill="{paint}" stroke="{esc(fills[i])}" '
                    'stroke-width="0.8"/>'
                )
            label = labels[i] if parts else f"{labels[i]} (0 throughout)"
            self.legend.append(LegendItem(label, "area", fill=fills[i], pattern=pat))
            lower = upper

    def colored_line(
        self,
        x: npt.ArrayLike,
        y: npt.ArrayLike,
        value: npt.ArrayLike,
        bins: Sequence[float],
        colors: Sequence[str],
        *,
        width: float = 2.4,
        max_points: int = MAX_POINTS,
    ) -> None:
        """A trajectory whose segments are coloured by ``value`` (binned by ``bins``)."""
        xa = np.asarray(x, dtype=np.float64)
        ya = np.asarray(y, dtype=np.float64)
        va = np.asarray(value, dtype=np.float64)
        keep = stride(len(xa), max_points)
        px, py, pv = self.sx(xa[keep]), self._clip_y(self.sy(ya[keep])), va[keep]
        if len(px) < 2:
            return
        halo = self._path_d(px, py)
        if halo:
            self._body.append(
                f'<path d="{halo}" fill="none" stroke="#000000" stroke-width="{width + 1.8:g}" '
                'stroke-linecap="round" stroke-linejoin="round"/>'
            )
        which = np.digitize(np.nan_to_num(pv[:-1], nan=0.0), np.asarray(bins)) - 1
        which = np.clip(which, 0, len(colors) - 1)
        ok = np.isfinite(px[:-1]) & np.isfinite(py[:-1]) & np.isfinite(px[1:]) & np.isfinite(py[1:])
        for b, color in enumerate(colors):
            seg = np.flatnonzero(ok & (which == b))
            if not len(seg):
                continue
            # join consecutive segments of the same bin into one run
            # (a run's first segment adds its start point M, every segment its end point L)
            run_start = np.concatenate([[True], np.diff(seg) > 1])
            at_end = np.arange(len(seg)) + np.cumsum(run_start)
            point = np.empty(len(seg) + int(run_start.sum()), dtype=np.int64)
            point[at_end] = seg + 1
            point[at_end[run_start] - 1] = seg[run_start]
            cmd = np.full(len(point), "L")
            cmd[at_end[run_start] - 1] = "M"
            d = _moves(cmd.tolist(), px[point], py[point])
            self._body.append(
                f'<path d="{d}" fill="none" stroke="{esc(color)}" '
                f'stroke-width="{width:g}" stroke-linecap="round" stroke-linejoin="round"/>'
            )

    def polygon(
        self,
        x: npt.ArrayLike,
        y: npt.ArrayLike,
        *,
        fill: str,
        opacity: float = 0.3,
        label: str = "",
    ) -> None:
        d = self._path_d(self.sx(x), self._clip_y(self.sy(y)))
        if d:
            self._back.append(
                f'<path d="{d}z" fill="{esc(fill)}" fill-opacity="{opacity:g}" stroke="none"/>'
            )
        if label:
            self.legend.append(LegendItem(label, "band", fill=fill))

    def rects(
        self, cells: Sequence[tuple[float, float, float, float, str]], *, title: str = ""
    ) -> None:
        """Filled rectangles in data coordinates: (x0, y0, x1, y1, fill)."""
        parts = []
        for x0, y0, x1, y1, fill in cells:
            a, b = sorted((float(self.sx(x0)), float(self.sx(x1))))
            c, d = sorted((float(self.sy(y0)), float(self.sy(y1))))
            parts.append(
                f'<rect x="{_num(a)}" y="{_num(c)}" width="{_num(max(b - a, 0.6))}" '
                f'height="{_num(max(d - c, 0.6))}" fill="{esc(fill)}"/>'
            )
        if parts:
            t = f"<title>{esc(title)}</title>" if title else ""
            self._body.append(f"<g>{t}{''.join(parts)}</g>")

    def marker(
        self,
        x: float,
        y: float,
        *,
        shape: str = "diamond",
        size: float = 6.0,
        fill: str = "#000000",
        title: str = "",
        text: str = "",
        elem_id: str = "",
        href: str = "",
        css_class: str = "",
    ) -> None:
        if not (math.isfinite(x) and math.isfinite(y)):
            return
        px, py = float(self.sx(x)), float(np.clip(self.sy(y), self.top, self.bottom))
        s = size
        if shape == "circle":
            geo = f'<circle cx="{_num(px)}" cy="{_num(py)}" r="{_num(s * 0.8)}"/>'
        elif shape == "triangle":
            geo = (
                f'<path d="M{_num(px)} {_num(py + s)}l{_num(-s)} {_num(-1.7 * s)}h{_num(2 * s)}z"/>'
            )
        elif shape == "square":
            geo = f'<rect x="{_num(px - s * 0.8)}" y="{_num(py - s * 0.8)}" width="{_num(1.6 * s)}" height="{_num(1.6 * s)}"/>'
        else:
            geo = f'<path d="M{_num(px)} {_num(py - s)}l{_num(s)} {_num(s)}l{_num(-s)} {_num(s)}l{_num(-s)} {_num(-s)}z"/>'
        t = f"<title>{esc(title)}</title>" if title else ""
        if text:
            fits = px + s + 3 + text_width(text) <= self.right - 2
            tx, anchor = (px + s + 3, "start") if fits else (px - s - 3, "end")
            ty = py - s - 4 if py - s - 4 >= self.top + 15 else py + s + 15
            self.label(tx, ty, text, anchor=anchor)
        ident = f' id="{esc(elem_id)}"' if elem_id else ""
        cls = f' class="{esc(css_class)}"' if css_class else ""
        g = f'<g{ident}{cls} fill="{esc(fill)}" stroke="#ffffff" stroke-width="1">{t}{geo}</g>'
        if href:
            g = f'<a href="{esc(href)}">{g}</a>'
        self._front.append(g)

    def label(
        self, x: float, y: float, text: str, *, anchor: str = "start", fixed: bool = False
    ) -> None:
        """A text label at pixel (x, y), moved up or down inside the plot at render time
        when it would overlap another label."""
        self._labels.append(
            _Label(x, y, text, anchor, fixed=fixed, y_range=(self.top + 14, self.bottom - 4))
        )

    def strip(
        self,
        x0: float,
        x1: float,
        y: float,
        *,
        color: str,
        text: str,
        href: str,
        elem_id: str,
        title: str,
    ) -> None:
        """A finding's interval as a labelled strip at pixel row ``y`` of the top margin,
        linking to ``href``, with a highlight band over the plot (class ``hl``, shown when
        the group is the URL's target)."""
        c = esc(color)
        self._front.append(
            f'<a href="{esc(href)}"><g id="{esc(elem_id)}" class="fmark">'
            f"<title>{esc(title)}</title>"
            f'<rect class="hl" x="{_num(x0)}" y="{_num(self.top)}" width="{_num(x1 - x0)}" '
            f'height="{_num(self.bottom - self.top)}" fill="{c}" fill-opacity="0"/>'
            f'<rect x="{_num(x0)}" y="{_num(y)}" width="{_num(x1 - x0)}" height="5" fill="{c}"/>'
            f'<path d="M{_num(x0)} {_num(y)}v{_num(self.top - y)}" stroke="{c}" stroke-width="1.2"/>'
            f'<text x="{_num(x0 + 2)}" y="{_num(y + 13)}" class="lbl">{esc(text)}</text></g></a>'
        )
        self._labels.append(_Label(x0 + 2, y + 13, text, fixed=True, css_class=""))

    def text(
        self,
        x: float,
        y: float,
        text: str,
        *,
        anchor: str = "start",
        css_class: str = "lbl",
        data: bool = True,
    ) -> None:
        px = float(self.sx(x)) if data else x
        py = float(self.sy(y)) if data else y
        self._labels.append(
            _Label(px, py, text, anchor, css_class, y_range=(self.top + 14, self.bottom - 4))
        )

    def _labels_svg(self) -> str:
        out = []
        for lab, y in place_labels(self._labels):
            if not lab.css_class:
                continue  # drawn by its owner (a finding strip); only kept clear of
            out.append(
                f'<text x="{_num(lab.x)}" y="{_num(y)}" text-anchor="{esc(lab.anchor)}" '
                f'class="{esc(lab.css_class)}">{esc(lab.text)}</text>'
            )
        return "".join(out)

    # assembly
    def _axes_svg(self) -> tuple[str, str]:
        """(the grid, drawn under the data; the frame, ticks and axis labels, over it)."""
        out: list[str] = []
        xt = nice_ticks(min(self.x0, self.x1), max(self.x0, self.x1), 8)
        yt = (
            list(self.y_ticks_fixed)
            if self.y_ticks_fixed is not None
            else nice_ticks(min(self.y0, self.y1), max(self.y0, self.y1), 5)
        )
        grid = []
        for v in xt:
            p = _num(float(self.sx(v)))
            if self.grid:
                grid.append(f"M{p} {_num(self.top)}V{_num(self.bottom)}")
            out.append(f'<path d="M{p} {_num(self.bottom)}v5" stroke="#000" stroke-width="1"/>')
            out.append(
                f'<text x="{p}" y="{_num(self.bottom + 19)}" text-anchor="middle" class="tick">'
                f"{esc(tick_label(v, xt))}</text>"
            )
        for i, v in enumerate(yt):
            p = _num(float(self.sy(v)))
            if self.grid:
                grid.append(f"M{_num(self.left)} {p}H{_num(self.right)}")
            lab = self.y_tick_labels[i] if self.y_tick_labels is not None else tick_label(v, yt)
            out.append(f'<path d="M{_num(self.left - 5)} {p}h5" stroke="#000" stroke-width="1"/>')
            out.append(
                f'<text x="{_num(self.left - 8)}" y="{_num(float(p) + 4.5)}" text-anchor="end" class="tick">'
                f"{esc(lab)}</text>"
            )
        grid_svg = (
            f'<path d="{"".join(grid)}" stroke="#d9d9d9" stroke-width="0.8" fill="none"/>'
            if grid
            else ""
        )
        out.append(
            f'<rect x="{_num(self.left)}" y="{_num(self.top)}" width="{_num(self.right - self.left)}" '
            f'height="{_num(self.bottom - self.top)}" fill="none" stroke="#000" stroke-width="1"/>'
        )
        if self.x_label:
            xt_title = f"<title>{esc(self.x_title)}</title>" if self.x_title else ""
            out.append(
                f'<text x="{_num((self.left + self.right) / 2)}" y="{_num(self.height - 10)}" '
                f'text-anchor="middle" class="axl">{xt_title}{esc(self.x_label)}</text>'
            )
        if self.y_label:
            cy = (self.top + self.bottom) / 2
            out.append(
                f'<text transform="translate(16 {_num(cy)}) rotate(-90)" text-anchor="middle" '
                f'class="axl">{esc(self.y_label)}</text>'
            )
        return grid_svg, "".join(out)

    def _legend_svg(self) -> tuple[str, int]:
        """The legend (wrapped onto as many rows as needed) and its row count."""
        if not self.legend:
            return "", 0
        out: list[str] = []
        x = self.left
        y = 32.0
        rows = 1
        seen: set[str] = set()
        for item in self.legend:
            if item.label in seen:
                continue
            seen.add(item.label)
            w = 28 + 7.4 * len(item.label) + 16
            if x + w > self.width - 4 and x > self.left:
                x = self.left
                y += 19
                rows += 1
            if item.kind == "line":
                out.append(f'<path d="M{_num(x)} {_num(y - 5)}h24" {item.style.attrs()}/>')
            elif item.kind == "marker":
                out.append(
                    f'<rect x="{_num(x + 8)}" y="{_num(y - 9)}" width="8" height="8" '
                    f'fill="{esc(item.fill)}"/>'
                )
            else:
                paint = f"url(#{esc(self._pid(item.pattern))})" if item.pattern else esc(item.fill)
                op = ' fill-opacity="0.6"' if item.kind == "band" and not item.pattern else ""
                out.append(
                    f'<rect x="{_num(x)}" y="{_num(y - 12)}" width="24" height="12" '
                    f'fill="{paint}"{op} stroke="{esc(item.fill)}" stroke-width="0.8"/>'
                )
            out.append(
                f'<text x="{_num(x + 29)}" y="{_num(y)}" class="leg">{esc(item.label)}</text>'
            )
            x += w
        return "".join(out), rows

    def render(self, *, aria_label: str = "") -> str:
        clip_id = esc(self._pid("clip"))
        legend, legend_rows = self._legend_svg()
        extra = 19 * max(legend_rows - 1, 0)
        height = self.height + extra
        head = (
            f'<svg xmlns="http://www.w3.org/2000/svg" viewBox="0 0 {self.width} {height}" '
            f'width="{self.width}" height="{height}" role="img" '
            f'aria-label="{esc(aria_label or self.title)}" font-family="{esc(FONT)}"'
            + (f' id="{esc(self.svg_id)}"' if self.svg_id else "")
            + ">"
        )
        style = f"<style>{SVG_STYLE}</style>"
        defs = (
            f'<defs><clipPath id="{clip_id}"><rect x="{_num(self.left)}" y="{_num(self.top)}" '
            f'width="{_num(self.right - self.left)}" height="{_num(self.bottom - self.top)}"/></clipPath>'
            + "".join(self._defs)
            + "</defs>"
        )
        title = (
            f'<text x="{_num(self.left)}" y="14" class="ttl">{esc(self.title)}</text>'
            if self.title
            else ""
        )
        grid, frame = self._axes_svg()
        plot = (
            f'<g clip-path="url(#{clip_id})">'
            + "".join(self._back)
            + grid
            + "".join(self._body)
            + "</g>"
        )
        shift = f'<g transform="translate(0 {extra})">' if extra else "<g>"
        return (
            head
            + style
            + defs
            + title
            + legend
            + shift
            + plot
            + frame
            + "".join(self._front)
            + self._labels_svg()
            + "</g></svg>"
        )
