"""The ablation study: cells trained and evaluated for real on tiny data, on Dask and locally, resumed after an
interruption without recomputing a finished cell; the paper's values and its marking rule."""

from __future__ import annotations

import json
import re
from pathlib import Path
from typing import Any

import pytest
from conftest import shared_root
from test_results import make_toy_dataset

from imubench.data import Dataset, DatasetMeta, DatasetWriter
from imubench.studies.ablations import Budget, cell_path, mark, plan_cells, run_ablations
from imubench.studies.paper_ablations import PAPER_MODELS, PAPER_VARIANTS, paper_cell

TINY = Budget("tiny", epochs=1, model_params=(("hidden", 4), ("layers", 1)), note="tests")


def tiny_dataset(path: Path) -> Dataset:
    """Seven short toy trials split 3 train / 2 val / 2 test (the pipeline needs all three splits)."""
    toy = make_toy_dataset(path.with_name("toy-src.h5"), n_test=7, n_train=0, t=80, name="tiny")
    ids = toy.split("test")
    meta = DatasetMeta(name="tiny", version="1", fs=toy.fs, segments=toy.segments,
                       splits={"train": ids[:3], "val": ids[3:5], "test": ids[5:]},
                       provenance={"seed": 0, "scale": 1.0})  # fmt: skip
    with DatasetWriter(path, meta) as wr:
        for tid in ids:
            wr.add(toy.trial(tid))
    return Dataset(path)


class Trainer:
    """The real training pipeline, counting its calls; ``stop_at`` raises KeyboardInterrupt on that call (a
    user pressing Ctrl-C, or the machine going down, in the middle of the study)."""

    def __init__(self, stop_at: int | None = None) -> None:
        self.calls: list[str] = []
        self.stop_at = stop_at

    def __call__(self, model: str, dataset: Any, config: Any, **kwargs: Any) -> Any:
        from imubench.training import train

        self.calls.append(f"{model}:{config.use_magnetometer}")
        if self.stop_at is not None and len(self.calls) == self.stop_at:
            raise KeyboardInterrupt
        return train(model, dataset, config, **kwargs)


@pytest.fixture()
def tiny(tmp_path: Path) -> Dataset:
    pytest.importorskip("imubench.training", reason="the training pipeline (issue 14) is not on this branch yet")
    return tiny_dataset(tmp_path / "tiny.h5")


def test_two_cells_on_a_dask_local_cluster_then_nothing_to_redo(tiny: Dataset, tmp_path: Path) -> None:
    distributed = pytest.importorskip("distributed", reason="the optional 'dask' extra is not installed")
    root = tmp_path / "study"
    # Worker threads, not processes: the same client/scheduler path, without two more torch imports in the suite.
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=False, dashboard_address=None) as cl:
        study = run_ablations([str(tiny.path)], ["lstm"], ["baseline", "no-mag"], TINY, backend="dask",
                              scheduler=cl.scheduler_address, root=root, progress=False)  # fmt: skip
    assert not study.failures, study.failures
    recs = {r["variant"]: r for r in study.records}
    assert set(recs) == {"baseline", "no-mag"} and not any(r["cached"] for r in recs.values())
    for variant, rec in recs.items():
        assert 0 < rec["qad_mean_deg"] < 180 and rec["epochs_run"] == 1 and rec["latency_ms_median"] > 0
        assert rec["recipe"]["use_magnetometer"] is (variant != "no-mag") and rec["recipe"]["epochs"] == 1
        on_disk = json.loads(cell_path(root, TINY, tiny, "lstm", variant).read_text())
        assert on_disk["qad_mean_deg"] == rec["qad_mean_deg"]
    table = study.format()
    assert "budget 'tiny': 1 epochs (paper: 25)" in table and "hidden=4" in table
    # A rerun (here locally) finds both cells finished and trains nothing.
    trainer = Trainer()
    again = run_ablations([str(tiny.path)], ["lstm"], ["baseline", "no-mag"], TINY, root=root, trainer=trainer,
                          progress=False)  # fmt: skip
    assert trainer.calls == [] and all(r["cached"] for r in again.records)
    assert {r["variant"]: r["qad_mean_deg"] for r in again.records} == {v: r["qad_mean_deg"] for v, r in recs.items()}


def test_interrupted_study_resumes_without_recomputing_the_finished_cell(tiny: Dataset, tmp_path: Path) -> None:
    root = tmp_path / "study"
    cells = ([str(tiny.path)], ["lstm"], ["baseline", "no-mag"], TINY)
    first = Trainer(stop_at=2)
    with pytest.raises(KeyboardInterrupt):
        run_ablations(*cells, root=root, trainer=first, progress=False)
    finished = cell_path(root, TINY, tiny, "lstm", "baseline")
    assert first.calls == ["lstm:True", "lstm:False"] and finished.exists()
    assert not cell_path(root, TINY, tiny, "lstm", "no-mag").exists()
    before = finished.read_bytes()
    second = Trainer()
    study = run_ablations(*cells, root=root, trainer=second, progress=False)
    assert second.calls == ["lstm:False"]  # only the unfinished cell trains
    assert finished.read_bytes() == before
    recs = {r["variant"]: r for r in study.records}
    assert recs["baseline"]["cached"] and not recs["no-mag"]["cached"]
    assert recs["baseline"]["qad_mean_deg"] == json.loads(before)["qad_mean_deg"]


def test_a_cell_killed_mid_training_resumes_and_counts_all_its_training_time(tiny: Dataset, tmp_path: Path) -> None:
    two = Budget("tiny-2", epochs=2, model_params=(("hidden", 4), ("layers", 1)), note="tests")
    parts: list[float] = []

    def killed_after_one_epoch(model: str, dataset: Any, config: Any, **kwargs: Any) -> Any:
        from imubench.training import train

        parts.append(train(model, dataset, config, max_epochs=1, **kwargs).provenance["training"]["wall_s"])
        raise KeyboardInterrupt  # the worker dies after its first epoch's checkpoint

    root = tmp_path / "study"
    with pytest.raises(KeyboardInterrupt):
        run_ablations([str(tiny.path)], ["lstm"], ["baseline"], two, root=root, trainer=killed_after_one_epoch,
                      progress=False)  # fmt: skip
    (rec,) = run_ablations([str(tiny.path)], ["lstm"], ["baseline"], two, root=root, progress=False).records
    prov = json.loads(Path(rec["weights"]).with_suffix(".json").read_text())["training"]
    assert rec["epochs_run"] == 2 and len(prov["history"]) == 2  # resumed at epoch 2, not restarted
    assert rec["train_s"] == pytest.approx(prov["wall_s"]) and rec["train_s"] > parts[0] > 0


def test_plan_follows_the_paper_s_filled_cells() -> None:
    cells = plan_cells(["synth-ergowear"], None, None)
    assert len(cells) == 42  # 11 + 11 + 5 + 5 + 10: the paper's "-" are left out
    assert ("synth-ergowear", "tgcn", "mse") not in cells
    assert ("synth-ergowear", "lstm-mg-detach", "no-mag") not in cells
    assert len(plan_cells(["synth-ergowear"], None, None, all_cells=True)) == 55
    with pytest.raises(KeyError, match="unknown variant"):
        plan_cells(["synth-ergowear"], None, ["window-3"])


_STYLE = re.compile(r"(\\textbf\{\\underline\{|\\underline\{|\\textbf\{|\{)?\s*([\d.]+)\s*\$\\pm\$\s*([\d.\s]+)")


def _paper_rows(tex: str, label: str) -> dict[str, list[tuple[str, float] | None]]:
    """The rows of one of the paper's main ablation tables: per variant, per model ``(style, qad)`` or None."""
    body = tex[: tex.index(f"\\label{{{label}}}")]
    body = body[body.rindex("\\begin{tabular}") :]
    labels = {v.lower(): k for k, v in PAPER_VARIANTS.items()}
    rows = {}
    for line in body.splitlines():
        head, _, rest = line.partition("&")
        name = re.sub(r"\\textit\{(\w+)\}", r"\1", head).strip().lower()
        if name not in labels:
            continue
        cells = []
        for cell in rest.split("&"):
            m = _STYLE.search(cell)
            style = {"\\textbf{\\underline{": "better", "\\underline{": "slight", "\\textbf{": "baseline"}
            cells.append(None if m is None else (style.get(m.group(1), "worse"), float(m.group(2))))
        rows[labels[name]] = cells
    return rows


def test_paper_values_and_marks_match_the_paper_s_tables() -> None:
    tex_path = shared_root() / "reference" / "deep-inertial-pose.tex"
    if not tex_path.exists():
        pytest.skip(f"the paper's source is not at {tex_path}")
    tex = tex_path.read_text()
    disagree = []
    n = 0
    tables = (("synth-ergowear", "tab:table_abl_ergowear"), ("synth-mtwawinda", "tab:table_abl_mtwawinda"))
    for dataset, label in tables:
        rows = _paper_rows(tex, label)
        assert set(rows) == set(PAPER_VARIANTS)
        for variant, cells in rows.items():
            for model, cell in zip(PAPER_MODELS, cells, strict=True):
                ours = paper_cell(dataset, variant, model)
                assert (cell is None) == (ours is None), (dataset, variant, model)
                if cell is None:
                    continue
                assert ours["qad_mean_deg"] == cell[1], (dataset, variant, model)  # transcribed as published
                base = paper_cell(dataset, "baseline", model)["qad_mean_deg"]
                n += 1
                if mark(cell[1], base, variant) != cell[0]:
                    disagree.append((dataset, variant, model, cell[0], cell[1], base))
    assert n == 84
    # The rule (better / worse by < 1° / worse, against the column's baseline) gives the paper's own marks on
    # every cell but these, where the paper's typesetting disagrees with its numbers.
    assert disagree == [("synth-mtwawinda", "6d", "tgcn", "worse", 30.23, 37.21)]


def test_a_changed_budget_never_reuses_cells(tmp_path: Path) -> None:
    ds = make_toy_dataset(tmp_path / "toy.h5", n_test=1, n_train=0, t=40)
    a = cell_path(tmp_path, Budget("reduced", epochs=4), ds, "lstm", "baseline")
    b = cell_path(tmp_path, Budget("reduced", epochs=5), ds, "lstm", "baseline")
    assert a != b and a.parent.parent.name.startswith("reduced-")
    assert cell_path(tmp_path, Budget("reduced", epochs=4), ds, "lstm", "baseline") == a
    assert "batch 8 (paper: 64)" in Budget("x", epochs=4, batch_size=8).describe()


def test_without_datasets_the_study_opens_both_default_datasets(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    """No ``datasets``: the suite's two synthetic datasets, each at the budget's scale."""
    import imubench.data.catalog as catalog

    opened: list[tuple[str, Any]] = []

    def fake_open(name: str, scale: Any = None) -> Any:
        opened.append((name, scale))
        if len(opened) == 2:
            raise RuntimeError("stop here")
        return None

    monkeypatch.setattr(catalog, "open_dataset", fake_open)
    with pytest.raises(RuntimeError, match="stop here"):
        run_ablations(models=["lstm"], variants=["baseline"], budget="reduced", root=tmp_path)
    assert sorted(opened) == [("synth-ergowear", 0.1), ("synth-mtwawinda", 0.1)]
