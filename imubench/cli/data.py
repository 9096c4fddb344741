"""Dataset commands: ``datasets``, ``generate`` and ``import``."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import typer

from imubench.cli._common import FORMAT_OPTION, Format, emit_json, fail, parse_scale, resolve_jobs, table
from imubench.cli.app import app
from imubench.data.catalog import DATASETS, dataset_path, load_dataset
from imubench.data.dataset import Dataset
from imubench.paths import datasets_dir


def dataset_rows() -> list[dict[str, Any]]:
    """One row per dataset file present (synthetic datasets may exist at several scales), plus absent names."""
    rows: list[dict[str, Any]] = []
    for name, row in DATASETS.items():
        files = sorted((datasets_dir() / name).glob("*.h5"))
        if not files:
            rows.append({"name": name, "present": False, "kind": row.kind, "segments": row.n_segments,
                         "fs": row.fs, "obtain": row.obtain})  # fmt: skip
            continue
        for path in files:
            try:
                ds = Dataset(path)
            except Exception as err:  # noqa: BLE001 - a broken file is listed, not fatal
                rows.append({"name": name, "present": False, "path": str(path), "error": str(err)})
                continue
            rows.append(
                {
                    "name": name,
                    "present": True,
                    "kind": row.kind,
                    "version": ds.version,
                    "scale": ds.scale,
                    "seed": ds.seed,
                    "hardware": ds.hardware,
                    "release": ds.release,
                    "sha256": ds.sha256,
                    "size_mb": round(path.stat().st_size / 1e6, 2),
                    "segments": len(ds.segments),
                    "fs": ds.fs,
                    "splits": ds.split_summary(),
                    "path": str(path),
                }
            )
    return rows


@app.command()
def datasets(
    stats: str | None = typer.Option(None, "--stats", help="print descriptive statistics and splits of NAME"),
    scale: str | None = typer.Option(None, help="scale of the synthetic dataset for --stats and --write-fingerprints"),
    verify: bool = typer.Option(
        False,
        "--verify",
        help="read every file: check its content hash and its release fingerprint (within the stated tolerance)",
    ),
    write_fingerprints: bool = typer.Option(
        False,
        "--write-fingerprints",
        help="maintainers: commit the "
        "fingerprint of every present synthetic file at --scale (default 1) "
        "as its release's reference (imubench/data/releases/)",
    ),
    fmt: Format = FORMAT_OPTION,
) -> None:
    """List the known datasets: presence, release, hash, size and subjects/trials/samples per split."""
    if stats is not None:
        _print_stats(stats, parse_scale(scale), fmt)
        return
    if verify or write_fingerprints:
        from imubench.data import synth

        _verify(write_fingerprints, fmt, synth.resolve_scale(parse_scale(scale)))
        return
    rows = dataset_rows()
    if fmt is Format.json:
        emit_json(rows)
        return
    out = []
    for r in rows:
        if not r["present"]:
            out.append(
                {
                    "dataset": r["name"],
                    "present": "no",
                    "version": "",
                    "scale": "",
                    "seed": "",
                    "hardware": "",
                    "sha256": "",
                    "MB": "",
                    "train": "",
                    "val": "",
                    "test": "",
                    "how to get": r.get("obtain", r.get("error")),
                }
            )
            continue
        sp = r["splits"]

        def cell(split: str, sp: dict[str, Any] = sp) -> str:
            if split not in sp:
                return ""
            s = sp[split]
            return f"{s['subjects']} subj / {s['trials']} trials / {s['samples'] / 1e3:.1f}k"

        out.append({"dataset": r["name"], "present": "yes", "version": r["version"],
                    "scale": "" if r["scale"] is None else f"{r['scale']:g}",
                    "seed": "" if r["seed"] is None else r["seed"], "hardware": r["hardware"] or "",
                    "sha256": r["sha256"][:12],
                    "MB": f"{r['size_mb']:.2f}", "train": cell("train"), "val": cell("val"), "test": cell("test"),
                    "how to get": ""})  # fmt: skip
    typer.echo(table(out, disable_numparse=True))  # cells are formatted already: 0.005 must not print as 0.01


def _verify(write: bool, fmt: Format, scale: float) -> None:
    from imubench.data import release

    out, bad = [], False
    for r in dataset_rows():
        if "path" not in r:
            continue  # a dataset name with no file: nothing to verify
        if not r["present"]:  # a file that cannot be read (truncated, empty, not HDF5) fails the check, named
            bad = True
            line = f"UNREADABLE: {r.get('error', 'cannot be opened')}"
            out.append({"file": r["path"], "release": None, "sha256": None, "status": "unreadable",
                        "problems": [line], "line": line})  # fmt: skip
            continue
        ds = Dataset(r["path"])
        if write:
            if ds.scale != scale or r["kind"] != "synthetic":
                continue
            path = release.write_reference(ds, progress=fmt is Format.table)
            out.append({"file": r["path"], "release": ds.release, "sha256": ds.sha256, "written": str(path)})
            continue
        check = release.verify_dataset(ds, progress=fmt is Format.table)
        bad |= check.status == release.MISMATCH
        out.append(
            {
                "file": r["path"],
                "release": ds.release,
                "sha256": ds.sha256,
                **check.record(),
                "worst": check.worst,
                "problems": list(check.problems),
                "line": check.describe(),
            }
        )
    if fmt is Format.json:
        emit_json(out)
    else:
        for o in out:
            typer.echo(f"{Path(o['file']).name}: {o['line']}" if "line" in o else f"wrote {o['written']}")
        if not write:
            typer.echo(
                f"tolerance: every per-trial channel mean and std within {release.TOLERANCE:g} (absolute, "
                "in the field's unit) of the committed fingerprint"
            )
    if bad:
        raise typer.Exit(1)


def _print_stats(name: str, scale: float | str | None, fmt: Format) -> None:
    from imubench.data import stats

    ds = load_dataset(name, scale=scale, progress=fmt is Format.table)
    desc = stats.descriptive_table(ds).reset_index()
    splits = stats.split_table(ds).reset_index()
    if fmt is Format.json:
        emit_json({"dataset": ds.describe(), "descriptive": desc.to_dict(orient="records"),
                   "splits": splits.to_dict(orient="records")})  # fmt: skip
        return
    typer.echo(f"{ds.name} (version {ds.version}, scale {ds.scale}, sha256 {ds.sha256[:12]})\n")
    typer.echo(table(desc.to_dict(orient="records"), floatfmt=".3f"))
    typer.echo("")
    typer.echo(table(splits.to_dict(orient="records"), floatfmt=".1f"))


@app.command()
def generate(
    name: str = typer.Argument(..., help="synth-ergowear or synth-mtwawinda"),
    scale: str | None = typer.Option(None, help="multiplies trial durations; 1.0 = the paper's sample counts"),
    seed: int = typer.Option(0, help="generator seed; the same seed gives identical data and hash"),
    force: bool = typer.Option(False, help="regenerate even if the file exists"),
    jobs: int | None = typer.Option(
        None, "--jobs", "-j", help="worker processes (default: the available cores; same bytes for any)"
    ),
    hardware: str = typer.Option(
        "profile",
        help="'profile' (the documented hardware), 'noise-free' (every "
        "sensor, mounting and field error off, the paper's calibration pipeline kept) "
        "or 'ideal' (readings exactly in the segment frame); each a separate file",
    ),
    split: str | None = typer.Option(
        None,
        "--split",
        help="generate only this split ('test': the fresh-subject section's files, ..._test.h5; "
        "the same trials as the whole file)",
    ),
    fmt: Format = FORMAT_OPTION,
) -> None:
    """Generate a simulated CIP-like dataset (deterministic in the seed)."""
    from imubench.data.catalog import info as catalog_info

    if catalog_info(name).kind != "synthetic":
        fail(f"{name!r} is not a synthetic dataset; use `imubench import` for real recordings")
    s = parse_scale(scale)
    if jobs is not None:
        jobs = resolve_jobs(jobs)  # every argument is validated before anything is deleted
    if seed < 0:
        fail(f"--seed must be a non-negative integer, got {seed}")
    path = dataset_path(name, s, seed, hardware, split)
    if path.exists() and force:
        path.unlink()
    ds = load_dataset(name, scale=s, seed=seed, progress=True, jobs=jobs, hardware=hardware, split_only=split)
    if fmt is Format.json:
        emit_json({**ds.describe(), "hardware": ds.hardware, "path": str(ds.path), "splits": ds.split_summary()})
    else:
        typer.echo(f"{ds.name}: sha256 {ds.sha256}\n{ds.path}")


import_app = typer.Typer(help="Import a real dataset from a downloaded copy into the canonical format.",
                         no_args_is_help=True)  # fmt: skip
app.add_typer(import_app, name="import")


def _report(result: Any, fmt: Format) -> None:
    if isinstance(result, Path):
        ds = Dataset(result)
        payload: dict[str, Any] = {**ds.describe(), "path": str(result), "splits": ds.split_summary()}
    else:
        payload = result.to_dict() if hasattr(result, "to_dict") else dict(result)
    if fmt is Format.json:
        emit_json(payload)
        return
    if hasattr(result, "summary"):
        typer.echo(result.summary())
        return
    for key, value in payload.items():
        typer.echo(f"{key}: {value}")


@import_app.command("broad")
def import_broad_cmd(
    path: Path = typer.Argument(..., exists=True, help="folder with BROAD's data_hdf5 (and/or data_mat) files"),
    fmt: Format = FORMAT_OPTION,
) -> None:
    """Import BROAD trials (HDF5 and .mat) as the canonical `broad` dataset (split test = all trials)."""
    from imubench.data.importers.broad import import_broad

    _report(import_broad(path, progress=fmt is Format.table), fmt)


@import_app.command("cip-ergowear")
def import_cip_ergowear(
    path: Path = typer.Argument(..., exists=True, help="raw CIP Ergowear tree or ErgowearDataset.npz"),
    fmt: Format = FORMAT_OPTION,
) -> None:
    """Import the real CIP Ergowear recordings as `cip-ergowear`."""
    from imubench.data.importers.cip import import_cip

    _report(import_cip("ergowear", path, progress=fmt is Format.table), fmt)


@import_app.command("cip-mtwawinda")
def import_cip_mtwawinda(
    path: Path = typer.Argument(..., exists=True, help="raw CIP MTwAwinda tree or MTwAwindaDataset.npz"),
    fmt: Format = FORMAT_OPTION,
) -> None:
    """Import the real CIP MTw Awinda recordings as `cip-mtwawinda`."""
    from imubench.data.importers.cip import import_cip

    _report(import_cip("mtwawinda", path, progress=fmt is Format.table), fmt)
