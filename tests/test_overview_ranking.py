"""The overview ranks only the releases that hold reference rows: a row that is "rank 1 of 1" in a release of its own
(a scale-0.1 or 2-second run) is listed apart, never above the baselines, in the printed overview and on the site."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from imubench import leaderboard as lb
from imubench.leaderboard.render import group_of
from imubench.site import build_site
from tests.test_site import make_result


def row(ds: str, name: str, rank: int, qad: float, board: str = lb.REFERENCE, release: str = "") -> lb.Row:
    return lb.Row(dataset=ds, dataset_version="1", dataset_sha256=ds * 4, scale=1.0, split="test",
                  split_sha256="x", n_trials=3, rank=rank, name=name, version="1.0", family="classical",
                  kind="baseline", qad_mean_deg=qad, qad_std_deg=1.0, heading_rmse_deg=None,
                  inclination_rmse_deg=None, latency_ms_median=0.01, latency_ms_std=0.0, flagged=False,
                  date="", cpu=None, content_sha256="", board=board, release=release or f"{ds}@1:scale-1")  # fmt: skip


def _board_rows() -> list[lb.Row]:
    """Two baselines on the reference release, "mine" alone in a scale-0.1 release of its own, and "mine" also on
    the reference release (third of three there)."""
    return [row("ergo", "a", 1, 10.0), row("ergo", "b", 2, 12.0), row("ergo", "mine", 3, 14.0, lb.LOCAL),
            row("ergo", "mine", 1, 3.0, lb.LOCAL, release="ergo@1:scale-0.1"),
            row("ergo", "solo", 1, 1.0, lb.LOCAL, release="ergo@1:scale-0.1:2s")]  # fmt: skip


def test_a_rank_of_one_in_a_release_of_its_own_is_not_ranked() -> None:
    rows = _board_rows()
    assert lb.overview_order(rows) == [("a", "1.0", lb.REFERENCE), ("b", "1.0", lb.REFERENCE),
                                       ("mine", "1.0", lb.LOCAL)]  # fmt: skip
    assert [(r.name, r.release) for r in lb.overview_apart(rows)] == [("mine", "ergo@1:scale-0.1"),
                                                                      ("solo", "ergo@1:scale-0.1:2s")]  # fmt: skip


def test_the_printed_overview_lists_the_other_releases_apart() -> None:
    text = lb.format_overview(_board_rows())
    ranked, apart = text.split(lb.APART_TITLE)
    lines = [ln for ln in ranked.splitlines() if ln.startswith("| ")]
    assert [ln.split("|")[1].strip() for ln in lines[1:]] == ["a 1.0", "b 1.0", "mine 1.0 *(local)*"]
    assert "scale-0.1" not in lines[0]  # no column for a release without reference rows
    assert "14.00 ± 1.00" in lines[3] and "3.00" not in ranked
    apart = " ".join(apart.split())  # tabulate's padding aside
    assert "| solo 1.0 *(local)* | ergo `ergo@1:scale-0.1:2s` test | 1 of 1 |" in apart
    assert "| mine 1.0 *(local)* | ergo `ergo@1:scale-0.1` test | 1 of 1 |" in apart


def test_without_any_reference_row_every_release_is_ranked() -> None:
    """A local board rendered alone has no reference release to rank by: every release counts, as before."""
    rows = [r for r in _board_rows() if r.board == lb.LOCAL]
    assert set(lb.ranked_groups(rows)) == {group_of(r) for r in rows}
    assert lb.overview_apart(rows) == []
    assert lb.APART_TITLE not in lb.format_overview(rows)


def test_the_site_overview_ranks_the_reference_releases_only(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    ref = tmp_path / "reference"
    monkeypatch.setenv("IMUBENCH_REFERENCE_LEADERBOARD", str(ref))
    lb.write_entry(make_result("madgwick-marg", 25.0, 0.003), directory=ref)
    lb.write_entry(make_result("integral", 24.0, 0.002), directory=ref)
    small = make_result("my-filter", 2.0, 0.004, family="user")
    small["dataset"]["scale"] = 0.1  # another release: its own table, rank 1 of 1
    lb.write_entry(small)
    index = (build_site(tmp_path / "site", stats=False).out / "index.html").read_text()
    overview = index[index.index('<section id="overview">') : index.index("</section>")]
    ranked = overview[: overview.index('id="apart"')]
    names = [n.strip() for n in re.findall(r"<tr><td class=\"name\">([^<]+)", ranked)]
    assert names == ["integral", "madgwick-marg"]
    assert "scale-0.1" not in ranked
    apart = overview[overview.index('id="apart"') :]
    assert "my-filter" in apart and "scale-0.1" in apart and ">1 of 1<" in apart
    assert re.search(r'<section class="release" id="synth-ergowear-[^"]*scale-0.1', index)  # its table stays
