"""The site's two per-entry figures as small static SVG written directly (no JavaScript, no matplotlib).

Why not matplotlib here: one matplotlib SVG boxplot is about 41 KB and 0.18 s to draw, so a 500-entry
board would need about 20 MB and 90 s for its detail pages alone; these are 2-5 KB and well under a
millisecond each. Points of the scatter are links with a tooltip (``<title>``), which matplotlib's SVG
does not give. Every text is escaped here: names come from submitters.

- :func:`scatter_svg`: QAD (°) against full-body streaming latency (ms, log axis when it spans more than a
  decade), the Pareto front (lower QAD and lower latency are better) drawn as a staircase, each point's latency
  interquartile range as a horizontal bar, and hollow the front points that are on it only by a latency difference
  the measurement cannot resolve (:func:`unresolved_front`; the board's rule,
  :func:`imubench.leaderboard.rows.latency_resolved`, on the site).
- :func:`boxplot_svg`: the paper's per-segment QAD boxplot from an entry's per-segment statistics (box =
  25th-75th percentile, line = median, triangle = mean, whiskers = 5th and 95th percentiles), the same
  definition as :func:`imubench.plots.boxplot_figure`.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from html import escape
from typing import Any

#: Colours of the DESIGN's families; any other family gets one of ``_EXTRA`` by a stable hash of its name.
FAMILY_COLORS = {"classical": "#1f77b4", "peer": "#ff7f0e", "model-free": "#2ca02c", "hybrid-complementary": "#d62728",
                 "hybrid-cff": "#9467bd", "user": "#8c564b"}  # fmt: skip
_EXTRA = ("#e377c2", "#7f7f7f", "#bcbd22", "#17becf", "#aec7e8", "#ffbb78")


def family_color(family: str) -> str:
    """A fixed colour for ``family`` (deterministic for families outside the DESIGN's list too)."""
    if family in FAMILY_COLORS:
        return FAMILY_COLORS[family]
    return _EXTRA[sum(family.encode()) % len(_EXTRA)]


@dataclass(frozen=True)
class Point:
    """One scatter point: latency (ms, > 0), QAD mean (°), its label, link, family and row id."""

    latency_ms: float
    qad_deg: float
    label: str
    href: str
    family: str
    row_id: str
    #: The latency's 25th and 75th percentile (ms); None where the entry was timed before the quartiles.
    latency_q25: float | None = None
    latency_q75: float | None = None


def _iqr_overlap(p: Point, q: Point) -> bool | None:
    if None in (p.latency_q25, p.latency_q75, q.latency_q25, q.latency_q75):
        return None
    return q.latency_q25 <= p.latency_q75 and p.latency_q25 <= q.latency_q75  # type: ignore[operator]


def unresolved_front(points: Sequence[Point], front: Sequence[Point] | None = None,
                     resolved: Callable[[Point, Point], bool | None] | None = None) -> dict[str, str]:  # fmt: skip
    """``{row_id: label}`` of the front points that are on the front only by a latency difference the measurement
    cannot resolve: a more accurate point (lower QAD) not told apart from them in latency, named by its label (the
    most accurate such point). ``resolved(p, q)``: True/False, None where unknown (default: their interquartile
    ranges do not overlap); points without quartiles are never marked (nothing to tell)."""
    front = pareto_front(points) if front is None else front

    def same(p: Point, q: Point) -> bool:
        if resolved is None:
            return bool(_iqr_overlap(p, q))
        return resolved(p, q) is False

    out: dict[str, str] = {}
    for p in front:
        if p.latency_q25 is None or p.latency_q75 is None:
            continue
        rivals = [q for q in points if q.qad_deg < p.qad_deg and same(p, q)]
        if rivals:
            out[p.row_id] = min(rivals, key=lambda q: (q.qad_deg, q.label)).label
    return out


def pareto_front(points: Sequence[Point]) -> list[Point]:
    """Points no other point beats on both latency and QAD (ties: the earlier in latency, then QAD order)."""
    front: list[Point] = []
    best = math.inf
    for p in sorted(points, key=lambda p: (p.latency_ms, p.qad_deg, p.label)):
        if p.qad_deg < best:
            front.append(p)
            best = p.qad_deg
    return front


def _nice_step(span: float, n: int = 5) -> float:
    raw = span / max(n, 1)
    mag = 10 ** math.floor(math.log10(raw)) if raw > 0 else 1.0
    return next(m * mag for m in (1, 2, 2.5, 5, 10) if m * mag >= raw)


def _linear_ticks(lo: float, hi: float) -> list[float]:
    step = _nice_step(hi - lo)
    start = math.floor(lo / step) * step
    return [round(start + i * step, 10) for i in range(int((hi - start) / step + 1.5)) if start + i * step <= hi + 1e-9]


def _fmt_tick(v: float) -> str:
    return f"{v:.0f}" if abs(v) >= 10 else f"{v:g}"


def _open(
    cls: str, label: str, size: tuple[int, int], box: tuple[float, float, float, float], ydata_max: float
) -> tuple[Callable[[float], float], list[str]]:
    """The start of a figure: svg element, plot frame, y grid, ticks and the "QAD (°)" label; returns the
    map from degrees to y and the parts. ``box`` is (left, top, width, height) of the plot area in px."""
    ml, mt, pw, ph = box
    ymax = ydata_max or 1.0
    yticks = _linear_ticks(0.0, ymax)
    ymax = max(ymax, yticks[-1])

    def fy(v: float) -> float:
        return mt + ph - v / ymax * ph

    w, h = size
    out = [f'<svg xmlns="http://www.w3.org/2000/svg" class="{cls}" viewBox="0 0 {w} {h}" width="{w}" height="{h}" '
           f'role="img" aria-label="{escape(label)}">',
           f'<rect x="{ml}" y="{mt}" width="{pw}" height="{ph}" class="frame"/>']  # fmt: skip
    for t in yticks:
        y = fy(t)
        out.append(
            f'<line x1="{ml}" y1="{y:.1f}" x2="{ml + pw}" y2="{y:.1f}" class="grid"/>'
            f'<text x="{ml - 6}" y="{y + 4:.1f}" class="tick" text-anchor="end">{_fmt_tick(t)}</text>'
        )
    out.append(
        f'<text transform="translate(14 {mt + ph / 2}) rotate(-90)" class="axis" text-anchor="middle">'
        f"{'QAD mean (°)' if cls == 'scatter' else 'QAD (°)'}</text>"
    )
    return fy, out


def scatter_svg(points: Sequence[Point], title: str, width: int = 640, height: int = 360,
                resolved: Callable[[Point, Point], bool | None] | None = None) -> str:  # fmt: skip
    """SVG of QAD against latency with the Pareto front; an empty list gives a short note instead. ``resolved``:
    whether two points' latencies are told apart (:func:`unresolved_front`)."""
    if not points:
        return ""
    ml, mr, mt, mb = 56, 16, 28, 44
    pw, ph = width - ml - mr, height - mt - mb
    xs = [p.latency_ms for p in points]
    xs += [v for p in points for v in (p.latency_q25, p.latency_q75) if v is not None and v > 0]
    lo, hi = min(xs), max(xs)
    log = hi / lo > 10
    if log:
        a, b = math.floor(math.log10(lo)), math.ceil(math.log10(hi))
        b = b if b > a else a + 1

        def fx(v: float) -> float:
            return ml + (math.log10(v) - a) / (b - a) * pw

        xticks = [10.0**k for k in range(a, b + 1)]
    else:
        pad = (hi - lo) * 0.08 or hi * 0.1 or 1.0
        x0, x1 = max(lo - pad, 0.0), hi + pad

        def fx(v: float) -> float:
            return ml + (v - x0) / (x1 - x0) * pw

        xticks = [t for t in _linear_ticks(x0, x1) if x0 <= t <= x1]
    fy, out = _open("scatter", title, (width, height), (ml, mt, pw, ph), max(p.qad_deg for p in points) * 1.1)
    out.append(f'<text x="{ml}" y="16" class="t">{escape(title)}</text>')
    for t in xticks:
        x = fx(t)
        label = f"{t:g}" if not log else (f"{t:g}" if 1e-3 <= t <= 1e3 else f"1e{round(math.log10(t))}")
        out.append(
            f'<line x1="{x:.1f}" y1="{mt}" x2="{x:.1f}" y2="{mt + ph}" class="grid"/>'
            f'<text x="{x:.1f}" y="{mt + ph + 16}" class="tick" text-anchor="middle">{label}</text>'
        )
    out.append(
        f'<text x="{ml + pw / 2}" y="{height - 8}" class="axis" text-anchor="middle">full-body streaming '
        f"latency per step (ms{', log scale' if log else ''})</text>"
    )
    front = pareto_front(points)
    if front:
        # The staircase: everything above-right of it is dominated by a point on it.
        d = [f"M{fx(front[0].latency_ms):.1f},{mt}"]
        for i, p in enumerate(front):
            d.append(f"L{fx(p.latency_ms):.1f},{fy(p.qad_deg):.1f}")
            nxt = fx(front[i + 1].latency_ms) if i + 1 < len(front) else ml + pw
            d.append(f"L{nxt:.1f},{fy(p.qad_deg):.1f}")
        out.append(f'<path d="{" ".join(d)}" class="front"/>')
    on_front = {p.row_id for p in front}
    unresolved = unresolved_front(points, front, resolved)
    for p in sorted(points, key=lambda p: p.row_id in on_front):  # front points drawn last, on top
        cls = "pt front-pt" if p.row_id in on_front else "pt"
        color = family_color(p.family)
        iqr, note = "", ""
        if p.latency_q25 is not None and p.latency_q75 is not None and p.latency_q25 > 0:
            y = fy(p.qad_deg)
            iqr = (f'<line x1="{fx(p.latency_q25):.1f}" y1="{y:.1f}" x2="{fx(p.latency_q75):.1f}" y2="{y:.1f}" '
                   f'class="iqr-bar" stroke="{color}"/>')  # fmt: skip
            note = f" [IQR {p.latency_q25:.4g}-{p.latency_q75:.4g}]"
        if p.row_id in unresolved:
            cls += " unresolved"
            note += f"; on the front by a latency difference not resolved from {unresolved[p.row_id]}"
        elif p.row_id in on_front:
            note += " (Pareto front)"
        fill = f'fill="#fff" stroke="{color}" stroke-width="2"' if p.row_id in unresolved else f'fill="{color}"'
        out.append(f'<a href="{escape(p.href)}" class="{cls}" data-row="{escape(p.row_id)}" '
                   f'data-family="{escape(p.family)}"><title>{escape(p.label)}: QAD {p.qad_deg:.2f}°, '
                   f'{p.latency_ms:.4g} ms{escape(note)}</title>{iqr}'
                   f'<circle cx="{fx(p.latency_ms):.1f}" cy="{fy(p.qad_deg):.1f}" '
                   f'r="{5 if p.row_id in on_front else 4}" {fill}/></a>')  # fmt: skip
    placed: list[tuple[float, float, float]] = []
    for p in front[:12]:  # label the front only: 500 labels would be unreadable
        x, y = fx(p.latency_ms) + 7, fy(p.qad_deg)
        w = 6.2 * len(p.label)
        if x + w > ml + pw:  # no room on the right: write it to the left of the point
            x -= w + 14
        # Greedy: the first vertical offset whose box clears every label already placed.
        for dy in (-6, 14, -20, 28, -34, 42):
            if all(abs(y + dy - py) >= 12 or x + w < px or x > px + pwid for px, py, pwid in placed):
                break
        placed.append((x, y + dy, w))
        out.append(f'<text x="{x:.1f}" y="{y + dy:.1f}" class="lbl">{escape(p.label)}</text>')
    out.append("</svg>")
    return "".join(out)


def boxplot_svg(per_segment: Sequence[dict[str, Any]], width: int | None = None, height: int = 300) -> str:
    """SVG boxplot of QAD (°) per segment from ``per_segment`` rows (keys ``qad_q25_deg`` etc.); "" when absent."""
    keys = ("qad_p05_deg", "qad_q25_deg", "qad_median_deg", "qad_q75_deg", "qad_p95_deg")
    segs = [s for s in per_segment if all(isinstance(s.get(k), int | float) for k in keys)]
    if not segs:
        return ""
    ml, mr, mt, mb = 48, 12, 12, 86
    step = 42
    width = width or max(360, ml + mr + step * len(segs))
    pw, ph = width - ml - mr, height - mt - mb
    step = pw / len(segs)
    ymax = max(float(s["qad_p95_deg"]) for s in segs) * 1.08
    fy, out = _open("boxplot", "QAD per segment", (width, height), (ml, mt, pw, ph), ymax)
    bw = min(22.0, step * 0.6)
    for i, s in enumerate(segs):
        cx = ml + step * (i + 0.5)
        p05, q1, med, q3, p95 = (fy(float(s[k])) for k in keys)
        name = escape(str(s.get("segment", i)))
        tip = (
            f"{name}: median {float(s['qad_median_deg']):.2f}°, IQR {float(s['qad_q25_deg']):.2f}-"
            f"{float(s['qad_q75_deg']):.2f}°, 5-95 % {float(s['qad_p05_deg']):.2f}-{float(s['qad_p95_deg']):.2f}°"
        )
        out.append(f'<g class="box"><title>{tip}</title>'
                   f'<line x1="{cx:.1f}" y1="{p05:.1f}" x2="{cx:.1f}" y2="{q1:.1f}" class="wh"/>'
                   f'<line x1="{cx:.1f}" y1="{q3:.1f}" x2="{cx:.1f}" y2="{p95:.1f}" class="wh"/>'
                   f'<line x1="{cx - bw / 4:.1f}" y1="{p05:.1f}" x2="{cx + bw / 4:.1f}" y2="{p05:.1f}" class="wh"/>'
                   f'<line x1="{cx - bw / 4:.1f}" y1="{p95:.1f}" x2="{cx + bw / 4:.1f}" y2="{p95:.1f}" class="wh"/>'
                   f'<rect x="{cx - bw / 2:.1f}" y="{q3:.1f}" width="{bw:.1f}" height="{max(q1 - q3, 0.5):.1f}" '
                   f'class="iqr"/><line x1="{cx - bw / 2:.1f}" y1="{med:.1f}" x2="{cx + bw / 2:.1f}" y2="{med:.1f}" '
                   f'class="med"/>')  # fmt: skip
        if isinstance(s.get("qad_mean_deg"), int | float):
            m = fy(float(s["qad_mean_deg"]))
            out.append(
                f'<path d="M{cx:.1f},{m - 4:.1f} L{cx + 4:.1f},{m + 3:.1f} L{cx - 4:.1f},{m + 3:.1f} Z" class="mean"/>'
            )
        out.append(
            f'<text transform="translate({cx + 3:.1f} {mt + ph + 10}) rotate(-45)" class="tick" '
            f'text-anchor="end">{name}</text></g>'
        )
    out.append("</svg>")
    return "".join(out)
