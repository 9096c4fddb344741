"""The static leaderboard site: content, escaping, scale (0 and 500 entries), the CLI, and a real browser.

The browser test drives Debian's ``chromium`` (or ``$IMUBENCH_CHROMIUM``) over the DevTools protocol with
:mod:`imubench.site.browser`; it is skipped, saying so, where no Chromium is installed.
"""

from __future__ import annotations

import hashlib
import re
from html.parser import HTMLParser
from pathlib import Path
from typing import Any

import pytest
from typer.testing import CliRunner

from imubench import leaderboard as lb
from imubench.cli import app
from imubench.site import SiteError, build_site
from imubench.site.browser import Chromium, find_chromium
from imubench.site.model import FAMILY_ORDER
from imubench.site.svg import Point, pareto_front

SEGMENTS = ("pelvis", "head", "left_hand")


def _sha(text: str) -> str:
    return hashlib.sha256(text.encode()).hexdigest()


def make_result(name: str, qad: float, latency: float | None, family: str = "classical",
                dataset: str = "synth-ergowear", sha: str | None = None, version: str = "1.0", n_trials: int = 3,
                summary_extra: dict[str, Any] | None = None, **estimator: Any) -> dict[str, Any]:  # fmt: skip
    """A schema-valid result dict with made-up scores (degrees, ms); per-segment percentiles included."""
    trials = [{"trial": f"subject0{i}_walk", "sequence": "walk", "qad_mean_deg": qad + i - 1, "qad_median_deg": qad,
               "qad_p95_deg": 2 * qad, "rmse_total_deg": qad + 1, "rmse_heading_deg": qad,
               "rmse_inclination_deg": qad / 2, "n_samples": 100} for i in range(n_trials)]  # fmt: skip
    segs = [{"segment": s, "qad_mean_deg": qad + k, "qad_median_deg": qad + k - 0.5, "qad_q25_deg": qad / 2,
             "qad_q75_deg": qad * 1.5 + k, "qad_p05_deg": qad / 4, "qad_p95_deg": qad * 2 + k}
            for k, s in enumerate(SEGMENTS)]  # fmt: skip
    return {
        "schema_version": 1, "suite_version": "0.1.0", "date": "2026-01-01T00:00:00+00:00", "wall_s": 1.0,
        "dataset": {"name": dataset, "version": "1.5.0", "sha256": sha or _sha(dataset), "scale": 1.0, "seed": 0},
        "split": {"name": "test", "trials_sha256": _sha("test" + dataset), "n_trials": n_trials},
        "estimator": {"name": name, "version": version, "family": family, "params": {"beta": 0.1},
                      "trained_on": [], "tuned_on": [], **estimator},
        "summary": {"qad_mean_deg": qad, "qad_std_deg": qad / 2, "qad_rmse_deg": qad * 1.2,
                    "heading_rmse_deg": qad, "inclination_rmse_deg": qad / 3,
                    "latency_ms_median": latency, "latency_ms_std": None if latency is None else latency / 10,
                    **(summary_extra or {})},
        "per_trial": trials, "per_segment": segs,
        "environment": {"python": "3.11", "numpy": "2", "torch": None, "cpu": "test cpu", "gpu": None,
                        "git_commit": None, "git_dirty": None},
        "seeds": {"dataset": 0}, "provenance": {"predictions_sha256": _sha(name + version + dataset)},
    }  # fmt: skip


def _add(d: dict[str, Any], kind: str = "baseline", meta: dict[str, Any] | None = None) -> Path:
    return lb.write_entry(d, kind=kind, meta=meta)


class _Links(HTMLParser):
    def __init__(self) -> None:
        super().__init__()
        self.refs: list[tuple[str, str, str]] = []  # (tag, attribute, value)

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        for k, v in attrs:
            if k in ("href", "src") and v is not None:
                self.refs.append((tag, k, v))


def _refs(page: Path) -> list[tuple[str, str, str]]:
    p = _Links()
    p.feed(page.read_text())
    return p.refs


def _section(index: str, dataset: str) -> str:
    start = index.index(f'<section class="release" id="{dataset}-')
    return index[start : index.index("</section>", start)]


def _small_board() -> None:
    _add(make_result("madgwick-marg", 25.0, 0.0026))
    _add(make_result("integral", 24.0, 0.0022))
    lstm = make_result("lstm", 12.0, 0.05, family="model-free", trained_on=["synth-ergowear:train"])
    lstm["provenance"]["training"] = {"epochs": 17, "recipe": {"lr": 0.001}}  # a learned row's weights record
    _add(lstm)
    _add(make_result("my-filter", 20.0, None, family="user"), kind="submission")
    _add(make_result("madgwick-marg", 9.0, 0.003, dataset="synth-mtwawinda"))


def test_index_detail_and_dataset_pages(tmp_path: Path) -> None:
    _small_board()
    report = build_site(tmp_path / "site", stats=False)
    site = report.out
    index = (site / "index.html").read_text()
    assert report.n_rows == 5 and report.n_files == len([p for p in site.rglob("*") if p.is_file()])
    assert report.n_bytes == sum(p.stat().st_size for p in site.rglob("*") if p.is_file())
    # One table per release, each with its release id and full content hash, and the ranking rule.
    for ds in ("synth-ergowear", "synth-mtwawinda"):
        assert f'<code class="sha">{_sha(ds)}</code>' in index
        assert f'<code class="release-id">{ds}@1.5.0:scale-1:seed-0:profile</code>' in index
    assert "ranked only within one dataset release" in index
    tables = re.findall(r'<table class="board sortable" id="t-([^"]+)">(.*?)</table>', index, re.S)
    assert len(tables) == 2
    ergo = next(body for slug, body in tables if slug.startswith("synth-ergowear"))
    # Rows in rank order (QAD ascending), the paper's value beside ours for the paper's filters only.
    assert re.findall(r'data-name="([^"]+)"', ergo) == ["lstm", "my-filter", "integral", "madgwick-marg"]
    assert "paper QAD (°)" in ergo and "23.23 ± 17.58" in ergo and "26.74 ± 27.77" in ergo
    # Families and sources to filter by come from the entries.
    section = _section(index, "synth-ergowear")
    assert re.findall(r'name="family" value="([^"]+)"', section) == ["classical", "model-free", "user"]
    assert re.findall(r'name="source" value="([^"]+)"', section) == ["local baseline", "local submission"]
    # The scatter plots rows with a latency only; the fastest and the most accurate are on the front.
    scatter = re.search(r'<svg[^>]*class="scatter".*?</svg>', section, re.S)
    assert scatter is not None
    pts = re.findall(r'<a href="[^"]+" class="(pt[^"]*)" data-row="[^"]*--([a-z-]+)__', scatter.group(0))
    assert sorted(n for _, n in pts) == ["integral", "lstm", "madgwick-marg"]
    assert {n for c, n in pts if "front-pt" in c} == {"integral", "lstm"}
    assert "without a measured latency" in index
    # Every link and source resolves inside the site; nothing is fetched from the network.
    pages = list(site.rglob("*.html"))
    assert len(pages) == 1 + 5 + 2
    for page in pages:
        for tag, attr, ref in _refs(page):
            if ref.startswith(("http://", "https://")):
                assert tag == "a", f"{page}: {tag} {attr}={ref} would load from the network"
                continue
            path, _, anchor = ref.partition("#")
            target = (page.parent / path).resolve() if path else page.resolve()
            assert target.is_file() and site.resolve() in target.parents, f"{page}: broken {attr}={ref}"
            assert not anchor or f'id="{anchor}"' in target.read_text(), f"{page}: no anchor for {ref}"
    # A detail page: parameters, provenance, per-segment boxes, per-trial rows, machine, reproduce command.
    lstm = next(site.glob("e/synth-ergowear*/lstm__1.0__*.html")).read_text()
    assert "synth-ergowear:train" in lstm and "<th>beta</th>" in lstm and "test cpu" in lstm
    assert "<th>training.epochs</th><td><code>17</code>" in lstm and "<th>training.recipe.lr</th>" in lstm
    assert lstm.count('<g class="box">') == len(SEGMENTS)
    assert len(re.findall(r"<tr[^>]*>\s*<td>subject0\d_walk</td>", lstm)) == 3
    assert "imubench evaluate lstm --dataset synth-ergowear --split test --scale 1 -p beta=0.1" in lstm
    sub = next(site.glob("e/synth-ergowear*/my-filter__*.html")).read_text()
    assert "imubench submit" in sub and "--name my-filter" in sub
    ds_page = (site / "d" / "synth-ergowear.html").read_text()
    assert "imubench generate synth-ergowear --scale 1" in ds_page and _sha("synth-ergowear") in ds_page


def test_rendering_is_deterministic_and_replaces_only_a_site(tmp_path: Path) -> None:
    _small_board()
    a, b = build_site(tmp_path / "a", stats=False).out, build_site(tmp_path / "b", stats=False).out

    def tree(root: Path) -> dict[str, bytes]:
        return {str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()}

    assert tree(a) == tree(b)
    build_site(a, stats=False)  # an earlier site is replaced
    assert tree(a) == tree(b)
    other = tmp_path / "mine"
    other.mkdir()
    (other / "notes.txt").write_text("keep me")
    with pytest.raises(SiteError, match="not empty and holds no imubench site"):
        build_site(other, stats=False)
    assert [p.name for p in other.iterdir()] == ["notes.txt"] and (other / "notes.txt").read_text() == "keep me"
    assert not [p for p in tmp_path.iterdir() if ".tmp-" in p.name or ".old-" in p.name]


HOSTILE = '<script>alert("x")</script>'


def test_everything_from_an_entry_is_escaped(tmp_path: Path) -> None:
    d = make_result("evil", 10.0, 0.01, family=f"user{HOSTILE}", version='1"><img src=x onerror=alert(1)>',
                    reference=HOSTILE)  # fmt: skip
    d["estimator"]["params"] = {HOSTILE: HOSTILE}
    d["per_segment"][0]["segment"] = HOSTILE
    d["per_trial"][0]["trial"] = HOSTILE
    d["environment"]["cpu"] = HOSTILE
    _add(d, kind="submission", meta={"description": HOSTILE, "url": "javascript:alert(1)", "authors": [HOSTILE]})
    site = build_site(tmp_path / "site", stats=False).out
    texts = {p: p.read_text() for p in site.rglob("*.html")}
    assert len(texts) == 3  # index, one detail page, one dataset page
    for page, text in texts.items():
        assert "<script>alert" not in text and "<img src=x" not in text, page
        assert 'href="javascript:' not in text.lower(), page
    detail = next(t for p, t in texts.items() if "/e/" in str(p))
    assert detail.count("&lt;script&gt;alert(") >= 7  # reference, description, authors, param, segment, trial, cpu
    assert "javascript:alert(1)" in detail  # shown as text, not a link
    for p in site.rglob("*"):
        assert site.resolve() in p.resolve().parents


def test_empty_board(tmp_path: Path) -> None:
    report = build_site(tmp_path / "site", stats=False)
    index = (report.out / "index.html").read_text()
    assert report.n_rows == 0 and 'id="empty"' in index and "imubench run-baselines" in index
    assert not (report.out / "e").exists()
    assert (report.out / "static" / "site.js").stat().st_size > 0


def test_500_entries_two_releases_all_families(tmp_path: Path) -> None:
    families = (*FAMILY_ORDER, "learned-new")  # a family the site has never heard of renders too
    n = 500
    for i in range(n):
        dataset = ("synth-ergowear", "synth-mtwawinda")[i % 2]
        latency = None if i % 10 == 0 else 0.001 * (1 + (i * 37) % 200)
        _add(make_result(f"est{i:03d}", 5 + (i * 53) % 300 / 10, latency, family=families[i % len(families)],
                         dataset=dataset, n_trials=2, summary_extra={"pos_mean_cm": i / 10}),
             kind="submission" if latency is None else "baseline")  # fmt: skip
    report = build_site(tmp_path / "site", stats=False)
    site = report.out
    index = (site / "index.html").read_text()
    assert report.n_rows == n and len(list(site.glob("e/*/*.html"))) == n
    assert len(re.findall(r'<tr id="[^"]+" data-family=', index)) == n
    for f in families:
        assert index.count(f'name="family" value="{f}"') == 2
    assert index.count('class="pt') == n - n // 10  # rows without a latency are not plotted
    assert index.count("position error (cm)</button>") == 2  # the column appears once entries have it
    # It stays small: well under 20 KB per row for the whole site (measured: see docs/site.md).
    assert report.n_bytes < 20_000 * n


def test_position_column_only_when_entries_have_it(tmp_path: Path) -> None:
    _add(make_result("a", 10.0, 0.01))
    index = (build_site(tmp_path / "s1", stats=False).out / "index.html").read_text()
    assert "position error" not in index
    _add(make_result("b", 11.0, 0.01, summary_extra={"pos_mean_cm": 4.25}))
    index = (build_site(tmp_path / "s2", stats=False).out / "index.html").read_text()
    assert "position error (cm)</button>" in index and ">4.25<" in index


def test_pareto_front() -> None:
    pts = [Point(lat, qad, n, "", "classical", n)
           for n, lat, qad in [("a", 1.0, 30.0), ("b", 2.0, 20.0), ("c", 3.0, 25.0), ("d", 4.0, 10.0),
                               ("e", 1.0, 40.0), ("f", 5.0, 10.0)]]  # fmt: skip
    assert [p.label for p in pareto_front(pts)] == ["a", "b", "d"]
    assert pareto_front([]) == []


def test_cli_writes_the_site_and_refuses_bad_options(tmp_path: Path) -> None:
    _small_board()
    runner = CliRunner()
    res = runner.invoke(app, ["leaderboard", "--format", "html", "--out", str(tmp_path / "site"), "--no-stats"])
    assert res.exit_code == 0, res.output
    assert "5 rows" in res.output and "KiB" in res.output and (tmp_path / "site" / "index.html").is_file()
    res = runner.invoke(app, ["leaderboard", "--format", "html"])
    assert res.exit_code == 2 and "--out DIR" in res.output
    res = runner.invoke(app, ["leaderboard", "--out", str(tmp_path / "x")])
    assert res.exit_code == 2 and "only for --format html" in res.output
    res = runner.invoke(app, ["leaderboard", "--format", "html", "--out", str(tmp_path), "--no-stats"])
    assert res.exit_code == 2 and "holds no imubench site" in res.output


def test_dataset_page_and_qad_over_time_from_a_local_run(tmp_path: Path) -> None:
    from helpers_env import synth_small

    from imubench.harness import evaluate

    ds = synth_small("synth-mtwawinda")
    result = evaluate("madgwick-imu", ds, progress=False)
    lb.write_entry(result)
    site = build_site(tmp_path / "site").out
    page = (site / "d" / "synth-mtwawinda.html").read_text()
    splits = ds.split_summary()
    for split, row in splits.items():
        assert f'<td>{split}</td><td class="num">{row["subjects"]}</td><td class="num">{row["trials"]}</td>' in page
    assert "Descriptive analysis" in page and "<td>Acc</td>" in page and "gyr_noise_dps_rthz" in page
    assert "(the same file as rows on this board)" in page
    detail = next(site.glob("e/*/madgwick-imu__*.html")).read_text()
    png = re.search(r'<img src="\.\./\.\./(e/[^"]+-qad-time\.png)"', detail)
    assert png is not None and (site / png.group(1)).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    if result.summary.get("pos_mean_cm") is not None:  # a body with a kinematic model: position columns too
        assert f"{result.summary['pos_mean_cm']:.2f} ±" in detail and "position (cm)</button>" in detail


needs_chromium = pytest.mark.skipif(find_chromium() is None,
                                    reason="no Chromium: install Debian's `chromium` (apt-get install -y chromium) "
                                           "or set $IMUBENCH_CHROMIUM to run the browser test")  # fmt: skip


@needs_chromium
def test_in_headless_chromium_sort_filter_open_detail(tmp_path: Path) -> None:
    _small_board()
    _add(make_result("vqf-9d", 22.0, 0.004, family="peer"))
    site = build_site(tmp_path / "site", stats=False).out
    table = "table[id^='t-synth-ergowear']"
    col = f"Array.from(document.querySelectorAll(\"{table} thead th\")).findIndex(th => th.dataset.key === 'qad_mean')"
    read = (
        f'(() => {{ const i = {col}; return Array.from(document.querySelectorAll("{table} tbody tr"))'
        ".filter(tr => !tr.hidden).map(tr => [tr.dataset.name, parseFloat(tr.children[i].textContent)]); })()"
    )
    with Chromium() as b:
        b.goto((site / "index.html").as_uri())
        start = b.eval(read)
        assert [n for n, _ in start] == ["lstm", "my-filter", "vqf-9d", "integral", "madgwick-marg"]
        b.click(f"{table} th[data-key='latency'] button")  # sort by latency: the submission (—) goes last
        assert [n for n, _ in b.eval(read)] == ["integral", "madgwick-marg", "vqf-9d", "lstm", "my-filter"]
        b.click(f"{table} th[data-key='qad_mean'] button")
        b.click(f"{table} th[data-key='qad_mean'] button")  # second click: descending
        order = b.eval(read)
        assert [q for _, q in order] == sorted((q for _, q in start), reverse=True)
        assert b.eval(f"document.querySelector(\"{table} th[data-key='qad_mean']\").getAttribute('aria-sort')") \
            == "descending"  # fmt: skip
        # Family filter: untick "classical"; its rows and scatter points go, the count says so.
        b.click("form[data-table^='t-synth-ergowear'] input[name=family][value=classical]")
        assert sorted(n for n, _ in b.eval(read)) == ["lstm", "my-filter", "vqf-9d"]
        assert b.eval("document.querySelector(\"form[data-table^='t-synth-ergowear'] output\").textContent") \
            == "3 of 5 rows"  # fmt: skip
        hidden = b.eval(
            "Array.from(document.querySelectorAll('svg.scatter a.pt')).filter(a => a.style.display"
            " === 'none').map(a => a.dataset.row.split('--')[1].split('__')[0])"
        )
        assert sorted(hidden) == ["integral", "madgwick-marg"]
        # Open a detail page by clicking the first visible row's link.
        b.click(f"{table} tbody tr:not([hidden]) td.name a", navigates=True)
        assert re.search(r"/e/synth-ergowear[^/]+/vqf-9d__1\.0__[0-9a-f]{8}\.html$", b.eval("location.href"))
        assert b.eval("document.getElementById('title').textContent").startswith("vqf-9d")
        assert b.eval("document.querySelectorAll('svg.boxplot g.box').length") == len(SEGMENTS)
        b.click("#trials th:nth-child(3) button")  # the per-trial table sorts too
        assert b.eval("document.querySelector('#trials th:nth-child(3)').getAttribute('aria-sort')") == "ascending"
        b.click("p.crumbs a", navigates=True)
        assert b.eval("location.pathname").endswith("/index.html")
        b.click("header nav a[href$='d/synth-mtwawinda.html']", navigates=True)
        assert b.eval("document.getElementById('title').textContent") == "synth-mtwawinda"
        assert b.errors == []


def test_an_entry_with_only_the_schemas_keys_renders(tmp_path: Path) -> None:
    d = make_result("bare", 10.0, None)
    d["per_segment"] = [{"segment": s} for s in SEGMENTS]  # no percentiles: no boxplot, a note instead
    d["per_trial"] = [{k: t[k] for k in ("trial", "qad_mean_deg", "rmse_total_deg", "rmse_heading_deg",
                                         "rmse_inclination_deg")} for t in d["per_trial"]]  # fmt: skip
    del d["dataset"]["seed"], d["estimator"]["tuned_on"]
    d["provenance"] = {}
    _add(d, kind="submission")
    site = build_site(tmp_path / "site", stats=False).out
    detail = next(site.glob("e/*/bare__*.html")).read_text()
    assert "no per-segment percentiles" in detail and "subject00_walk" in detail
    assert "No row of this release has a measured latency" in (site / "index.html").read_text()


def test_an_unwritable_out_is_one_clear_error(tmp_path: Path) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("x")
    with pytest.raises(SiteError, match="cannot write there"):
        build_site(blocker / "site", stats=False)
    assert blocker.read_text() == "x"


def test_a_malformed_entry_file_is_named_and_left_out(tmp_path: Path) -> None:
    path = _add(make_result("good", 10.0, 0.01))
    bad = path.with_name("broken__1.0.json")
    bad.write_text('{"not": "an entry"}')
    with pytest.warns(UserWarning, match="broken__1.0.json"):
        site = build_site(tmp_path / "site", stats=False).out
    index = (site / "index.html").read_text()
    assert 'id="skipped"' in index and "broken__1.0.json" in index and 'data-name="good"' in index
