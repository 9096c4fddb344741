"""What a dataset page shows: catalog facts, how to get the data, and, when the file is on this machine,
the paper's split and descriptive-statistics tables of it and the hardware profile it was simulated with.

The descriptive statistics read every sample (about 2-5 s per default-scale dataset), so they are cached
by content hash under ``<cache>/site/`` and computed once per dataset file.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from typing import Any

from imubench.errors import ImubenchError
from imubench.io import atomic_write_json
from imubench.paths import cache_dir
from imubench.results.identity import jsonable
from imubench.site.model import flatten


@dataclass
class DatasetPage:
    """One dataset page: ``releases`` on the board, and the local file's tables when it is present."""

    name: str
    slug: str
    info: Any = None  # imubench.data.catalog.DatasetInfo or None (a dataset the catalog does not know)
    obtain: str = ""
    releases: list[dict[str, Any]] = field(default_factory=list)
    local: dict[str, Any] | None = None  # name, version, sha256, scale, seed, hardware, path
    local_note: str = ""
    splits: list[dict[str, Any]] = field(default_factory=list)
    descriptive: list[dict[str, Any]] = field(default_factory=list)
    hardware: list[tuple[str, Any]] = field(default_factory=list)
    hardware_variant: str | None = None


def _descriptive(ds: Any) -> list[dict[str, Any]]:
    from imubench.data import stats

    path = cache_dir() / "site" / f"descriptive-{ds.sha256}.json"
    try:
        return json.loads(path.read_text())
    except (OSError, json.JSONDecodeError):
        pass
    df = stats.descriptive_table(ds).reset_index()
    rows = jsonable(df.to_dict(orient="records"))  # NaN -> None
    atomic_write_json(path, rows)
    return rows


def dataset_page(name: str, releases: list[dict[str, Any]], slug: str, stats: bool = True) -> DatasetPage:
    """Gather one dataset page; ``releases`` are the dataset records of the board's groups for ``name``."""
    from imubench.data import DATASETS, DatasetNotFoundError, load_dataset

    page = DatasetPage(name=name, slug=slug, releases=releases)
    page.info = DATASETS.get(name)
    if page.info is None:
        page.local_note = "This dataset is not in this imubench's catalog."
        return page
    seeds = sorted({r.get("seed") for r in releases if r.get("seed") is not None})
    scales = sorted({r.get("scale") for r in releases if isinstance(r.get("scale"), int | float)})
    seed, scale = (seeds[0] if seeds else 0), (scales[0] if scales else None)
    if page.info.kind == "synthetic":
        extra = (f" --scale {scale:g}" if scale is not None else "") + (f" --seed {seed}" if seed else "")
        page.obtain = page.info.obtain + extra
    else:
        page.obtain = page.info.obtain
    try:
        if page.info.kind == "synthetic":
            ds = load_dataset(name, scale=scale, seed=int(seed or 0), generate=False)
        else:
            ds = load_dataset(name, generate=False)
    except (ImubenchError, DatasetNotFoundError, ValueError, KeyError, OSError) as err:
        page.local_note = f"Not on this machine ({type(err).__name__}): the tables below need the file."
        return page
    page.local = {**ds.describe(), "seed": getattr(ds, "seed", None), "hardware": ds.hardware, "path": str(ds.path)}
    summary = ds.split_summary()
    order = [s for s in ("train", "val", "test") if s in summary] + sorted(set(summary) - {"train", "val", "test"})
    page.splits = [{"split": s, **summary[s]} for s in order]
    if stats:
        page.descriptive = _descriptive(ds)
    page.hardware_variant = ds.hardware
    if page.info.kind == "synthetic":
        from imubench.data.synth import PROFILES

        prof = PROFILES.get(name)
        if prof is not None:
            page.hardware = flatten(prof.to_dict())
    return page
