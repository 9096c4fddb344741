"""Leaderboard entries and rendering: where it lives, deterministic output, ranking, duplicates, flags."""

from __future__ import annotations

import csv
import io
import json
import shutil
from pathlib import Path

import pytest
from test_results import ToyTilt, make_toy_dataset

from imubench import leaderboard as lb
from imubench.data import Dataset
from imubench.harness import evaluate
from imubench.results import Result


@pytest.fixture(scope="module")
def two(tmp_path_factory: pytest.TempPathFactory) -> tuple[Dataset, Dataset]:
    root = tmp_path_factory.mktemp("toylb")
    return make_toy_dataset(root / "a.h5", seed=0), make_toy_dataset(root / "b.h5", seed=1)


def _res(ds: Dataset, yaw: float, tmp: Path) -> Result:
    return evaluate(ToyTilt(yaw_deg=yaw), ds, progress=False, out_dir=tmp)


def _named(r: Result, name: str, trained_on: list[str] | None = None) -> Result:
    d = r.to_dict()
    d["estimator"] |= {"name": name, "trained_on": trained_on or []}
    return Result.from_dict(d)


def test_directory_rule(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from imubench import sysinfo

    monkeypatch.setenv("IMUBENCH_HOME", str(tmp_path / "home"))
    monkeypatch.delenv(lb.ENV_VAR, raising=False)
    monkeypatch.delenv(lb.REFERENCE_ENV_VAR, raising=False)
    # From a source checkout the committed leaderboard/ is the reference board, but a user's own runs go to
    # the data home, so a clone stays clean ...
    checkout = tmp_path / "checkout"
    (checkout / "leaderboard").mkdir(parents=True)
    (checkout / "pyproject.toml").write_text("")
    monkeypatch.setattr(lb.store, "source_root", lambda: checkout)
    assert lb.reference_dir() == checkout / "leaderboard"
    assert lb.leaderboard_dir() == tmp_path / "home" / "leaderboard"
    # ... an installed package has no reference board.
    monkeypatch.setattr(lb.store, "source_root", lambda: tmp_path / "site-packages")
    assert lb.reference_dir() is None
    assert lb.leaderboard_dir() == tmp_path / "home" / "leaderboard"
    assert sysinfo.source_root().name  # the real helper still resolves
    monkeypatch.setenv(lb.ENV_VAR, str(tmp_path / "lb"))
    assert lb.leaderboard_dir() == tmp_path / "lb"
    assert lb.leaderboard_dir(tmp_path / "explicit") == tmp_path / "explicit"
    assert (tmp_path / "explicit" / "entries").is_dir()
    monkeypatch.setenv(lb.REFERENCE_ENV_VAR, str(tmp_path / "ref"))
    assert lb.reference_dir() == tmp_path / "ref"
    monkeypatch.setenv(lb.REFERENCE_ENV_VAR, "")
    assert lb.reference_dir() is None


def test_render_is_deterministic_ranked_per_dataset_hash_and_flags(two: tuple[Dataset, Dataset],
                                                                   tmp_path: Path) -> None:  # fmt: skip
    a, b = two
    results = [_named(_res(a, 30.0, tmp_path), "far"), _named(_res(a, 0.0, tmp_path), "near", ["toy:test"]),
               _named(_res(b, 0.0, tmp_path), "far")]  # fmt: skip
    d1, d2 = tmp_path / "lb1", tmp_path / "lb2"
    for r in results:
        lb.write_entry(r, directory=d1)
    for r in reversed(results):
        lb.write_entry(r, directory=d2)
    for fmt in lb.FORMATS:
        assert lb.leaderboard(fmt=fmt, directory=d1) == lb.leaderboard(fmt=fmt, directory=d2)
    rows = lb.load_rows(d1)
    groups = {(r.dataset_sha256, r.name): r for r in rows}
    assert len({r.dataset_sha256 for r in rows}) == 2
    assert groups[(b.sha256, "far")].rank == 1  # alone in its dataset hash: ranked separately
    ranked_a = sorted((r for r in rows if r.dataset_sha256 == a.sha256), key=lambda r: r.rank)
    assert [r.name for r in ranked_a] == sorted([r.name for r in ranked_a],
                                                key=lambda n: groups[(a.sha256, n)].qad_mean_deg)  # fmt: skip
    assert groups[(a.sha256, "near")].flagged and not groups[(a.sha256, "far")].flagged
    md = lb.leaderboard(directory=d1)
    assert md.count("## toy · release `toy@1:sha-") == 2 and a.sha256[:12] in md and "near †" in md
    parsed = list(csv.DictReader(io.StringIO(lb.leaderboard(fmt="csv", directory=d1))))
    assert len(parsed) == 3 and {p["name"] for p in parsed} == {"far", "near"}
    assert len(json.loads(lb.leaderboard(fmt="json", directory=d1))) == 3
    assert lb.leaderboard(dataset="other", directory=d1).strip().endswith("(no leaderboard entries)")
    with pytest.raises(ValueError, match="format must be one of"):
        lb.render(rows, "html")


def test_duplicate_rule_latest_date_wins(two: tuple[Dataset, Dataset], tmp_path: Path) -> None:
    a, _ = two
    d = tmp_path / "lb"
    old = _named(_res(a, 10.0, tmp_path), "dup")
    path = lb.write_entry(old, directory=d)
    newer = _named(_res(a, 40.0, tmp_path), "dup").to_dict()
    newer["date"] = "2999-01-01T00:00:00+00:00"
    newer["entry"] = {"kind": "baseline", "content_sha256": "f" * 64}
    (path.parent / "dup__copy.json").write_text(json.dumps(newer))
    rows = lb.load_rows(d)
    assert len(rows) == 1 and rows[0].qad_mean_deg == pytest.approx(newer["summary"]["qad_mean_deg"])


def test_write_entry_conflicts_and_overwrite(two: tuple[Dataset, Dataset], tmp_path: Path) -> None:
    a, _ = two
    d = tmp_path / "lb"
    p = lb.write_entry(_named(_res(a, 10.0, tmp_path), "x"), directory=d)
    before = p.read_bytes()
    assert lb.write_entry(_named(_res(a, 10.0, tmp_path), "x"), directory=d) == p  # same content: kept
    with pytest.raises(lb.SubmissionError, match="already exists"):
        lb.write_entry(_named(_res(a, 20.0, tmp_path), "x"), directory=d)
    assert p.read_bytes() == before
    lb.write_entry(_named(_res(a, 20.0, tmp_path), "x"), directory=d, overwrite=True)
    assert p.read_bytes() != before


def test_invalid_entry_file_is_named_and_skipped(two: tuple[Dataset, Dataset], tmp_path: Path) -> None:
    d = tmp_path / "lb"
    p = lb.write_entry(_named(_res(two[0], 0.0, tmp_path), "ok"), directory=d)
    shutil.copy(p, p.with_name("broken__1.json"))
    p.with_name("broken__1.json").write_text('{"schema_version": 1}')
    skipped: list[str] = []
    with pytest.warns(UserWarning, match="broken__1.json"):
        rows = lb.load_rows(d, skipped=skipped)
    assert [r.name for r in rows] == ["ok"]  # the good entry still renders
    assert len(skipped) == 1 and "broken__1.json" in skipped[0]


def test_overview_has_the_paper_shape() -> None:
    def row(ds: str, name: str, rank: int, qad: float, lat: float | None) -> lb.Row:
        return lb.Row(dataset=ds, dataset_version="1", dataset_sha256=ds * 4, scale=1.0, split="test",
                      split_sha256="x", n_trials=3, rank=rank, name=name, version="1.0", family="classical",
                      kind="baseline", qad_mean_deg=qad, qad_std_deg=1.0, heading_rmse_deg=None,
                      inclination_rmse_deg=None, latency_ms_median=lat, latency_ms_std=0.0, flagged=False,
                      date="", cpu=None, content_sha256="", board=lb.REFERENCE)  # fmt: skip

    rows = [row("ergo", "b", 1, 20.0, 0.01), row("ergo", "a", 2, 23.0, 0.02), row("mtw", "a", 1, 7.0, None)]
    lines = lb.format_overview(rows).splitlines()
    assert lines[0].startswith("| estimator") and "ergo" in lines[0] and "mtw" in lines[0]
    # 'a' (mean rank 1.5) before 'b' (rank 1 in one group only -> 1.0)? b has mean rank 1.0, so b first.
    assert lines[2].split("|")[1].strip() == "b 1.0" and lines[3].split("|")[1].strip() == "a 1.0"
    assert "—" in lines[2]  # b has no mtw entry
    assert "7.00 ± 1.00" in lines[3] and "0.0200" in lines[3]
    assert "## Overview" in lb.render(rows, "md")


def test_the_reference_page_names_registered_baselines_that_have_no_row(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A baseline with no entry on the reference board (e.g. no shipped weights) is listed with its registry
    reference, which says why; one with an entry is not. A local board's page has no such section."""
    from imubench.estimators import register_estimator, unregister_estimator

    ds = make_toy_dataset(tmp_path / "toy.h5")
    ref = tmp_path / "reference"
    monkeypatch.setenv("IMUBENCH_REFERENCE_LEADERBOARD", str(ref))
    register_estimator("toy-unshipped", ToyTilt, family="classical", baseline=True,
                       reference="Toy filter; no shipped weights: see docs/toy.md")  # fmt: skip
    try:
        result = evaluate(ToyTilt(), ds, out_dir=tmp_path / "res", progress=False)
        lb.write_entry(result, directory=ref)
        page = lb.write_markdown(ref).read_text()
        section = page.split("## Registered baselines without a row", 1)[1]
        assert "| toy-unshipped | classical | Toy filter; no shipped weights: see docs/toy.md |" in section
        assert f"| {result.estimator['name']} |" not in section
        local = lb.write_markdown(tmp_path / "local").read_text()
        assert "Registered baselines without a row" not in local
    finally:
        unregister_estimator("toy-unshipped")
