"""The SVG builder: tick labels, label placement, escaping by construction."""

from __future__ import annotations

import math
import re

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from reports import svg


def test_quarter_ticks_keep_their_second_decimal() -> None:
    # round-half-to-even once turned 0.25 into "0.2" and 0.75 into "0.8"
    ticks = [0.0, 0.25, 0.5, 0.75, 1.0]
    assert [svg.tick_label(v, ticks) for v in ticks] == ["0.00", "0.25", "0.50", "0.75", "1.00"]
    assert [svg.tick_label(v, [0.0, 2.5, 5.0]) for v in (0.0, 2.5, 5.0)] == ["0.0", "2.5", "5.0"]
    assert [svg.tick_label(v, [0.0, 50.0, 100.0]) for v in (0.0, 50.0)] == ["0", "50"]


@settings(max_examples=300, deadline=None)
@given(
    lo=st.floats(-1e6, 1e6, allow_nan=False),
    span=st.floats(1e-4, 1e6, allow_nan=False),
    target=st.integers(2, 10),
)
def test_every_tick_label_parses_back_to_its_tick(lo: float, span: float, target: int) -> None:
    ticks = svg.nice_ticks(lo, lo + span, target)
    labels = [svg.tick_label(v, ticks) for v in ticks]
    for v, text in zip(ticks, labels, strict=True):
        decimals = len(text.split(".")[1]) if "." in text else 0
        # within half a unit of the last displayed digit, and in practice exact
        assert abs(float(text.replace("−", "-")) - v) <= 0.5 * 10.0**-decimals
        assert math.isclose(float(text.replace("−", "-")), v, rel_tol=1e-9, abs_tol=1e-9 * span)
    assert len(set(labels)) == len(labels)  # no two ticks read the same


def test_overlapping_labels_are_moved_apart() -> None:
    a = svg._Label(100.0, 50.0, "τ_safe = 0.45", "end", y_range=(14.0, 200.0))
    b = svg._Label(60.0, 52.0, "revocation 308.2 s", y_range=(14.0, 200.0))
    (la, ya), (lb, yb) = svg.place_labels([a, b])
    assert not svg._hits(la.box(ya), lb.box(yb))
    assert ya == 50.0  # the first keeps its place


@settings(max_examples=60, deadline=None)
@given(
    spots=st.lists(
        st.tuples(
            st.floats(0, 400),
            st.floats(0, 300),
            st.text("ab mW1.", min_size=1, max_size=12),
            st.sampled_from(["start", "middle", "end"]),
            st.booleans(),
        ),
        max_size=40,
    )
)
def test_each_label_takes_the_nearest_free_offset(
    spots: list[tuple[float, float, str, str, bool]],
) -> None:
    """The rule, checked label by label against the boxes placed before it: a movable label
    sits at the first offset of 0, +15, -15, +30, ... (within its range) whose box meets no
    earlier box, or at the first offset of its range when none is free."""
    labels = [
        svg._Label(x, y, text, anchor, fixed=fixed, y_range=(20.0, 280.0))
        for x, y, text, anchor, fixed in spots
    ]
    keep_out = [(0.0, 0.0, 50.0, 40.0)]
    placed = svg.place_labels(labels, keep_out)
    assert [lab for lab, _ in placed] == sorted(labels, key=lambda lb: not lb.fixed)
    before = list(keep_out)
    for lab, y in placed:
        if lab.fixed:
            assert y == lab.y
        else:
            offsets = [0.0] + [d * k for k in range(1, 12) for d in (15.0, -15.0)]
            options = [lab.y + dy for dy in offsets if 20.0 <= lab.y + dy <= 280.0]
            free = [c for c in options if not any(svg._hits(lab.box(c), b) for b in before)]
            assert y == (free[0] if free else options[0] if options else lab.y)
        before.append(lab.box(y))


def test_hline_label_near_the_top_goes_below_the_line() -> None:
    ax = svg.Axes(x_domain=(0.0, 1.0), y_domain=(0.0, 150.0), margin=(44, 20, 52, 70))
    ax.hline(150.0, svg.Style(), text="stop bar 150 m")
    out = ax.render()
    y_line = float(ax.sy(150.0))
    y_text = float(out.split('class="lbl">stop bar 150 m')[0].rsplit('y="', 1)[1].split('"')[0])
    assert y_text - 12.5 > y_line  # the whole text is below the line, off the frame


def test_stacked_layer_with_zero_share_is_not_painted() -> None:
    ax = svg.Axes(x_domain=(0.0, 9.0), y_domain=(0.0, 3.0))
    x = np.arange(10.0)
    ax.stacked_area(x, [np.ones(10), np.zeros(10)], fills=["#111111", "#222222"], labels=["a", "b"])
    out = ax.render()
    painted = re.findall(r'<path d="[^"]*" fill="(#[0-9a-f]{6})"', out)
    assert "#111111" in painted and "#222222" not in painted  # legend swatches are rects
    assert [i.label for i in ax.legend] == ["a", "b (0 throughout)"]


def test_text_from_a_log_is_escaped_everywhere() -> None:
    bad = '"><script>alert(1)</script>'
    ax = svg.Axes(x_domain=(0.0, 1.0), y_domain=(0.0, 1.0), title=bad, svg_id=bad)
    ax.hline(0.5, svg.Style(), text=bad, label=bad)
    ax.marker(0.5, 0.5, text=bad, title=bad, elem_id=bad, href=bad)
    ax.strip(80.0, 120.0, 20.0, color=bad, text=bad, href=bad, elem_id=bad, title=bad)
    out = ax.render()
    assert "<script" not in out and "</script>" not in out
    assert out.count("&lt;script&gt;") >= 6  # title, id, labels, tooltips: all escaped
    assert not hasattr(ax, "raw")


@settings(deadline=None, max_examples=80)
@given(
    st.lists(
        st.tuples(
            st.sampled_from("ML"),
            st.floats(-1e7, 1e7, allow_nan=False)
            | st.sampled_from([-0.04, -0.05, 0.05, 0.25, 0.35, 10.0, -0.0]),
            st.floats(-1e7, 1e7, allow_nan=False),
        ),
        max_size=30,
    )
)
def test_moves_formats_each_point_as_num(points: list[tuple[str, float, float]]) -> None:
    """The path text formatted in one call is the one each point formatted alone gives:
    half-way values, -0.0 and numbers ending in .0 included ("-0", "10")."""
    cmd = [c for c, _, _ in points]
    x = np.array([p[1] for p in points], dtype=np.float64)
    y = np.array([p[2] for p in points], dtype=np.float64)
    want = "".join(f"{c}{svg._num(a)} {svg._num(b)}" for c, a, b in points)
    assert svg._moves(cmd, x, y) == want


def test_moves_by_hand() -> None:
    got = svg._moves(["M", "L", "L"], np.array([10.0, -0.04, 0.25]), np.array([2.96, 100.05, -3.0]))
    assert got == "M10 3L-0 100L0.2 -3"


def test_colored_line_joins_runs_of_one_bin() -> None:
    """Segments of one colour bin that follow each other form one run (one M); a bin's
    runs are separate (M again): bin 0 holds segments 0, 1 and 3, bin 1 segment 2."""
    ax = svg.Axes(x_domain=(0.0, 4.0), y_domain=(0.0, 1.0))
    x = np.arange(5.0)
    ax.colored_line(
        x, np.full(5, 0.5), [0.0, 0.0, 1.0, 0.0, 0.0], [0.0, 0.5], ["#111111", "#222222"]
    )
    px = [svg._num(float(ax.sx(v))) for v in x]
    py = svg._num(float(ax.sy(0.5)))
    out = ax.render()
    p = [f"{v} {py}" for v in px]
    assert f'd="M{p[0]}L{p[1]}L{p[2]}M{p[3]}L{p[4]}" fill="none" stroke="#111111"' in out
    assert f'd="M{p[2]}L{p[3]}" fill="none" stroke="#222222"' in out
