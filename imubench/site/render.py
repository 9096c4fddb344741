"""Render the leaderboard as a self-contained static site (Jinja2 templates, package CSS/JS, inline SVG figures).

Layout of the output folder (every link relative, so it works from disk and from any web server)::

    index.html                       overview (paper's table shape), one sortable/filterable table per release
    e/<release>/<estimator>.html     detail page per estimator × dataset release × split
    e/<release>/<estimator>-qad-time.png   QAD over time, only where the predictions are on this machine
    d/<dataset>.html                 dataset page
    static/site.css, static/site.js  copied from the package (no CDN, no server)
    .imubench-site                   marker: a folder holding it may be replaced by the next render

The folder is rendered beside the target and swapped in at the end (so files inside it need no atomic writes
of their own): a failed render leaves the old site as it was.
Every text from an entry is escaped by Jinja2's autoescape (and by :mod:`imubench.site.svg` in figures);
links from submitter metadata are kept only for http(s) URLs.
"""

from __future__ import annotations

import io
import json
import os
import shutil
import tempfile
import time
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

from imubench import leaderboard as lb
from imubench.errors import InputError
from imubench.leaderboard.rows import latency_resolved
from imubench.site import model, svg
from imubench.site.datasets import DatasetPage, dataset_page

MARKER = ".imubench-site"
STATIC_FILES = ("site.css", "site.js")


class SiteError(InputError):
    """The site cannot be written where asked (one line: what and why)."""


@dataclass
class SiteReport:
    """What :func:`build_site` wrote: folder, number of rows, files and bytes, and render time (s)."""

    out: Path
    n_rows: int
    n_files: int
    n_bytes: int
    seconds: float

    def to_dict(self) -> dict[str, Any]:
        return {"out": str(self.out), "rows": self.n_rows, "files": self.n_files, "bytes": self.n_bytes,
                "seconds": round(self.seconds, 3)}  # fmt: skip


def _num(x: Any, digits: int = 2) -> str:
    if isinstance(x, bool) or not isinstance(x, int | float) or x != x:
        return "—"
    return f"{x:.{digits}f}"


def _signed(x: Any, digits: int = 2) -> str:
    return _num(x, digits) if _num(x, digits) == "—" else f"{x:+.{digits}f}"


def _http_url(u: Any) -> str | None:
    """``u`` when it is an http(s) URL (so a ``javascript:`` link from a submitter never becomes a link)."""
    return u if isinstance(u, str) and u.lower().startswith(("http://", "https://")) else None


def _pretty(v: Any) -> str:
    return v if isinstance(v, str) else json.dumps(v, sort_keys=True, ensure_ascii=False)


def _flat(d: Any) -> list[tuple[str, Any]]:
    """A dict's items sorted by key, nested dicts as dotted keys (a learned row's ``training.epochs``)."""
    return model.flatten(dict(sorted(d.items()))) if isinstance(d, dict) else []


def _env() -> Any:
    import jinja2

    env = jinja2.Environment(loader=jinja2.PackageLoader("imubench.site", "templates"), autoescape=True,
                             undefined=jinja2.StrictUndefined, trim_blocks=True, lstrip_blocks=True,
                             keep_trailing_newline=True)  # fmt: skip
    env.filters.update(num=_num, signed=_signed, pretty=_pretty, http_url=_http_url, color=svg.family_color, flat=_flat)
    return env


def _local_predictions() -> dict[str, Path]:
    """``{predictions_sha256: result file}`` of this machine's results whose predictions file exists."""
    from imubench.paths import results_dir

    root = results_dir()
    out: dict[str, Path] = {}
    if not root.is_dir():
        return out
    for path in sorted(root.rglob("*.json")):
        try:
            d = json.loads(path.read_text())
        except (OSError, json.JSONDecodeError, UnicodeDecodeError):
            continue
        if not isinstance(d, dict):
            continue
        sha = (d.get("provenance") or {}).get("predictions_sha256")
        pred = (d.get("files") or {}).get("predictions")
        if isinstance(sha, str) and isinstance(pred, str) and Path(pred).exists():
            out.setdefault(sha, path)
    return out


def _qad_time_png(result_path: Path, trial: str) -> bytes:
    """QAD over time from :func:`imubench.plots.qad_time_figure`, as PNG: 17 noisy lines of a few thousand
    samples make a 0.7 MB SVG (0.3 MB with rasterised lines), a PNG at 80 dpi is a fraction of that."""
    from imubench.plots import qad_time_figure
    from imubench.results import Result

    fig = qad_time_figure(Result.load(result_path), trial=trial)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=80, metadata={"Software": None})
    return buf.getvalue()


def _scatter(g: model.Group) -> tuple[str, int, int]:
    """The QAD-latency figure of a group, the number of rows it leaves out (no latency) and of front points on
    the front by an unresolved latency difference."""
    pts = [svg.Point(float(r.row.latency_ms_median), float(r.row.qad_mean_deg), r.label, r.href, r.row.family,
                     r.row_id, r.row.latency_ms_q25, r.row.latency_ms_q75)
           for r in g.rows if isinstance(r.row.latency_ms_median, int | float) and r.row.latency_ms_median > 0
           and isinstance(r.row.qad_mean_deg, int | float)]  # fmt: skip
    title = f"{g.dataset.get('name')} · {g.split}: QAD against latency ({len(pts)} of {len(g.rows)} rows)"
    rows = {r.row_id: r.row for r in g.rows}

    def resolved(p: svg.Point, q: svg.Point) -> bool | None:
        return latency_resolved(rows[p.row_id], rows[q.row_id])

    figure = svg.scatter_svg(pts, title, resolved=resolved)
    return figure, len(g.rows) - len(pts), len(svg.unresolved_front(pts, resolved=resolved))


def _prepare_out(out: Path) -> Path:
    if out.exists() and not out.is_dir():
        raise SiteError(f"--out {out}: exists and is not a folder")
    if out.is_dir() and any(out.iterdir()) and not (out / MARKER).exists():
        raise SiteError(f"--out {out}: the folder is not empty and holds no imubench site ({MARKER}); "
                        "choose an empty or new folder")  # fmt: skip
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.tmp-", dir=out.parent))
    except OSError as err:
        raise SiteError(f"--out {out}: cannot write there ({err.strerror or err})") from None
    tmp.chmod(0o755)  # mkdtemp makes it private; a site is meant to be read (published, served)
    return tmp


def _swap_in(tmp: Path, out: Path) -> None:
    old = None
    if out.exists():
        old = out.parent / f".{out.name}.old-{os.getpid()}"
        out.rename(old)
    tmp.rename(out)
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)


def build_site(out: str | os.PathLike[str], directory: str | os.PathLike[str] | None = None,
               datasets: list[str] | None = None, stats: bool = True, qad_time: bool = True,
               board: str = "all") -> SiteReport:  # fmt: skip
    """Write the leaderboard ``directory`` (the board's default when None) as a static site into ``out``.

    ``datasets`` restricts to those dataset names; ``board`` "reference" or "local" to one board's rows.
    ``stats``: compute the descriptive statistics of local
    dataset files for the dataset pages (cached). ``qad_time``: draw QAD over time (degrees against s) for
    entries whose predictions are on this machine. Raises :class:`SiteError` when ``out`` is a non-empty
    folder that is not an earlier site. Identical entries and files give byte-identical pages.
    """
    from imubench import __version__

    t0 = time.perf_counter()
    out = Path(out)
    content = model.collect(directory, datasets, board)
    env = _env()
    tmp = _prepare_out(out)
    try:
        (tmp / "static").mkdir()
        for name in STATIC_FILES:
            (tmp / "static" / name).write_bytes(resources.files("imubench.site").joinpath("static", name).read_bytes())
        preds = _local_predictions() if qad_time else {}
        scatters = {g.slug: _scatter(g) for g in content.groups}
        names = sorted({g.dataset.get("name", "") for g in content.groups})
        pages = {n: dataset_page(n, [g.dataset for g in content.groups if g.dataset.get("name") == n],
                                 slug=model.safe(n), stats=stats) for n in names}  # fmt: skip
        from imubench.leaderboard.render import MOVEMENT_INTRO
        from imubench.leaderboard.sections import DELTAS, INTRO

        common = {"version": __version__, "rule": model.RULE, "n_rows": len(content.rows),
                  "robustness_intro": INTRO.replace("`", ""), "robustness_deltas": DELTAS,
                  "movement_intro": MOVEMENT_INTRO,
                  "nav_datasets": [(n, p.slug) for n, p in pages.items()]}  # fmt: skip
        for g in content.groups:
            for r in g.rows:
                _detail(env, tmp, g, r, preds, common)
        cells = {(lb.overview_key(r.row), g.slug): r for g in content.groups for r in g.rows}
        index = env.get_template("index.html.j2").render(
            root="", board=content, groups=content.groups, cells=cells, scatters=scatters, datasets=pages,
            title="imubench leaderboard", **common)  # fmt: skip
        (tmp / "index.html").write_text(index)
        for page in pages.values():
            _dataset(env, tmp, page, content, common)
        (tmp / MARKER).write_text(f"imubench {__version__} static site; safe to replace by the next render\n")
        _swap_in(tmp, out)
    except OSError as err:  # a full disk or a folder that vanished: one line, the old site untouched
        shutil.rmtree(tmp, ignore_errors=True)
        raise SiteError(f"--out {out}: writing the site failed ({err.strerror or err})") from None
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    files = [p for p in out.rglob("*") if p.is_file()]
    return SiteReport(
        out, len(content.rows), len(files), sum(p.stat().st_size for p in files), time.perf_counter() - t0
    )


def _detail(env: Any, tmp: Path, g: model.Group, r: model.SiteRow, preds: dict[str, Path],
            common: dict[str, Any]) -> None:  # fmt: skip
    path = tmp / r.href
    path.parent.mkdir(parents=True, exist_ok=True)
    trial = model.median_trial(r.entry)
    qad_time_note = ""
    result_path = preds.get(str(r.entry.get("provenance", {}).get("predictions_sha256")))
    if result_path is not None and trial is not None:
        try:
            png = _qad_time_png(result_path, trial)
            r.qad_time = r.href[: -len(".html")] + "-qad-time.png"
            (tmp / r.qad_time).write_bytes(png)
        except (OSError, ValueError, KeyError) as err:
            qad_time_note = f"QAD over time could not be drawn here: {err}"
    else:
        qad_time_note = (
            "The predictions of this entry are not on this machine, so QAD over time is not drawn. "
            "Run the command below, then render the site again."
        )
    html = env.get_template("detail.html.j2").render(
        root="../../", g=g, r=r, e=r.entry, box=svg.boxplot_svg(r.entry.get("per_segment", [])), trial=trial,
        qad_time_note=qad_time_note, command=model.reproduce_command(r.entry) if r.entry else "",
        title=f"{r.label} on {g.release}", dataset_slug=model.safe(g.dataset.get("name", "")), **common)  # fmt: skip
    path.write_text(html)


def _dataset(env: Any, tmp: Path, page: DatasetPage, board: model.Board, common: dict[str, Any]) -> None:
    groups = [g for g in board.groups if g.dataset.get("name") == page.name]
    html = env.get_template("dataset.html.j2").render(root="../", page=page, groups=groups,
                                                      title=f"dataset {page.name}", **common)  # fmt: skip
    (tmp / "d").mkdir(exist_ok=True)
    (tmp / "d" / f"{page.slug}.html").write_text(html)
