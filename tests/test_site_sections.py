"""The site shows what the printed board shows: the robustness, joint-angle and movement-type sections, the
heading-aligned QAD, and latency as median and interquartile range with tiers and the Pareto points that the
measurement cannot resolve."""

from __future__ import annotations

import re
import shutil
from pathlib import Path

import pytest

from imubench import leaderboard as lb
from imubench.leaderboard.sections import robustness_tables
from imubench.site import build_site
from tests.conftest import REPO_ROOT
from tests.test_site import make_result

COMMITTED_ROBUSTNESS = REPO_ROOT / "leaderboard" / "robustness"


def _entry(name: str, qad: float, lat: float | None, iqr: tuple[float, float] | None, joint: float | None = None,
           aligned: float | None = None, family: str = "classical") -> dict:  # type: ignore[type-arg]  # fmt: skip
    extra = {} if joint is None else {"joint_qad_mean_deg": joint}
    if aligned is not None:
        extra["qad_aligned_mean_deg"] = aligned
    d = make_result(name, qad, lat, family=family, summary_extra=extra)
    d["per_trial"][0]["sequence"] = "run"  # two kinds of trial (run: qad - 1; walk: qad and qad + 1)
    if iqr is not None:
        d["timing"] = {"latency_ms_median": lat, "latency_ms_q25": iqr[0], "latency_ms_q75": iqr[1]}
    return d


def _board(ref: Path) -> None:
    """Four rows: "fast" and "accurate" have overlapping latency IQRs, "slow" is resolved from both, "old" was
    timed before the quartiles (median and std only) and scored before the heading-aligned QAD."""
    lb.write_entry(_entry("fast", 20.0, 0.0040, (0.0038, 0.0046), joint=9.0, aligned=15.0), directory=ref)
    lb.write_entry(_entry("accurate", 10.0, 0.0044, (0.0041, 0.0050), joint=12.0, aligned=8.0), directory=ref)
    lb.write_entry(_entry("slow", 5.0, 0.0400, (0.0390, 0.0420), joint=4.0, aligned=4.5, family="model-free"),
                   directory=ref)  # fmt: skip
    lb.write_entry(_entry("old", 30.0, 0.0010, None), directory=ref)


@pytest.fixture()
def site(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> tuple[Path, str]:
    ref = tmp_path / "reference"
    monkeypatch.setenv("IMUBENCH_REFERENCE_LEADERBOARD", str(ref))
    _board(ref)
    (ref / "robustness").mkdir(parents=True)
    for path in sorted(COMMITTED_ROBUSTNESS.glob("*.json")):
        shutil.copy(path, ref / "robustness" / path.name)
    (ref / "robustness" / "broken.json").write_text("{not json")
    out = build_site(tmp_path / "site", stats=False).out
    return ref, (out / "index.html").read_text()


def _table(index: str, table_id_prefix: str) -> str:
    m = re.search(rf'<table class="board[^"]*" id="{table_id_prefix}[^"]*">(.*?)</table>', index, re.S)
    assert m is not None, f"no table {table_id_prefix}"
    return m.group(1)


def test_the_robustness_section_matches_the_printed_board(site: tuple[Path, str]) -> None:
    ref, index = site
    assert '<section id="robustness">' in index
    tables, skipped = robustness_tables(ref)
    assert len(tables) == len(list(COMMITTED_ROBUSTNESS.glob("*.json"))) and skipped == [
        ("broken.json", "reference", "JSONDecodeError")
    ]
    printed = lb.leaderboard(fmt="md", local=False)
    for t in tables:
        body = _table(index, f"t-{t.slug}")
        names = re.findall(r'<td class="name">([^<]+)</td>', body)
        assert names == [r["estimator"] for r in t.rows] and len(names) > 5
        # the printed board's table of the same release lists the same estimators in the same order
        part = printed.split(f"### {t.release} · split")[1].split("###")[0]
        assert [ln.split("|")[2].strip() for ln in part.splitlines() if re.match(r"\| \d+ ", ln)] == names
        first = t.rows[0]
        assert f"{first['graded_qad_deg']:.2f}" in body and f"{first['mean_increase_deg']:+.2f}" in body
    assert "skipped <code>broken.json</code> (reference board): JSONDecodeError" in index


def test_the_joint_angle_section_ranks_by_joint_qad(site: tuple[Path, str]) -> None:
    _, index = site
    assert '<section id="joint-angles">' in index
    body = _table(index, "j-")
    assert re.findall(r'<td class="name"><a href="[^"]+">([^<]+)</a>', body) == ["slow", "fast", "accurate"]


def test_the_movement_type_section_shows_each_rows_qad_per_sequence(site: tuple[Path, str]) -> None:
    _, index = site
    assert '<section id="movement-types">' in index
    body = _table(index, "m-")
    assert "<th>run (°)</th><th>walk (°)</th>" in body  # the entries' movement types, unknown ones by name
    pattern = r'<a href="[^"]+">([^<]+)</a>.*?</td>\s*' + r'<td class="num">([^<]+)</td>' * 3
    rows = re.findall(pattern, body, re.S)
    assert [r[0] for r in rows] == ["slow", "accurate", "fast", "old"]  # the headline table's order
    qad = {"slow": 5.0, "accurate": 10.0, "fast": 20.0, "old": 30.0}
    assert all(r[2] == f"{qad[r[0]] - 1:.2f}" and r[3] == f"{qad[r[0]] + 0.5:.2f}" for r in rows)


def test_heading_aligned_qad_column_and_detail(site: tuple[Path, str], tmp_path: Path) -> None:
    _, index = site
    body = _table(index, "t-synth-ergowear")
    assert "heading-aligned QAD (°)" in index
    fast = re.search(r'<tr id="[^"]*fast__[^"]*".*?</tr>', body, re.S)
    assert fast is not None and '<td class="num">15.00</td>' in fast.group(0)
    detail = next((tmp_path / "site").glob("e/*/accurate__*.html")).read_text()
    assert re.search(r'id="qad-aligned">8.00 ±', detail)
    old = next((tmp_path / "site").glob("e/*/old__*.html")).read_text()
    assert 'id="qad-aligned"' not in old  # scored before the field: nothing invented


def test_latency_median_iqr_tier_and_unresolved_pareto_points(site: tuple[Path, str], tmp_path: Path) -> None:
    _, index = site
    body = _table(index, "t-synth-ergowear")

    def cells(name: str) -> list[str]:
        tr = re.search(rf'<tr id="[^"]*--{name}__[^"]*".*?</tr>', body, re.S)
        assert tr is not None
        return re.findall(r"<td[^>]*>(.*?)</td>", tr.group(0), re.S)

    # fast and accurate overlap: one tier; slow is resolved from both; old has no quartiles, so no tier
    assert cells("fast")[-3:] == ["0.0040", "0.0038–0.0046", "1"]
    assert cells("accurate")[-3:] == ["0.0044", "0.0041–0.0050", "1"]
    assert cells("slow")[-3:] == ["0.0400", "0.0390–0.0420", "2"]
    assert cells("old")[-3:] == ["0.0010", "—", "—"]
    # The front is old, fast, accurate, slow (each more accurate and slower); fast is on it only by a latency
    # difference inside accurate's interquartile range: drawn hollow, named in its tooltip; old has no quartiles.
    scatter = re.search(r'<svg[^>]*class="scatter".*?</svg>', index, re.S)
    assert scatter is not None
    pts = dict((n, c) for c, n in re.findall(r'class="(pt[^"]*)" data-row="[^"]*--([a-z]+)__', scatter.group(0)))
    assert pts == {"old": "pt front-pt", "fast": "pt front-pt unresolved", "accurate": "pt front-pt",
                   "slow": "pt front-pt"}  # fmt: skip
    assert "not resolved from accurate" in scatter.group(0)
    assert scatter.group(0).count('class="iqr-bar"') == 3
    assert "(1 such point here)" in index
    detail = next((tmp_path / "site").glob("e/*/old__*.html")).read_text()
    assert "timed before the quartiles were measured" in detail


def test_printed_latency_cells(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    ref = tmp_path / "reference"
    monkeypatch.setenv("IMUBENCH_REFERENCE_LEADERBOARD", str(ref))
    _board(ref)
    text = lb.leaderboard(fmt="md")
    line = {ln.split("|")[3].strip(): " ".join(ln.split()) for ln in text.split("## synth-ergowear", 1)[1]
            .split("## ")[0].splitlines() if ln.startswith("| ") and "estimator" not in ln}  # fmt: skip
    assert "| 0.0040 [0.0038, 0.0046] t1 |" in line["fast"]
    assert "| 0.0044 [0.0041, 0.0050] t1 |" in line["accurate"]
    assert "| 0.0400 [0.0390, 0.0420] t2 |" in line["slow"]
    assert "| 0.0010 |" in line["old"]  # the median alone: its std was no measure of resolution
    assert "| 15.00 |" in line["fast"] and "| — |" in line["old"]  # heading-aligned QAD; "—" before it existed
