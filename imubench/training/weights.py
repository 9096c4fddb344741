"""Weights files of learned estimators: a torch ``state_dict`` (``.pt``) and its provenance (``.json``) beside it.

The ``.pt`` file holds only tensors and is read with ``torch.load(weights_only=True)``: loading never runs code
from the file. The provenance records the SHA-256 of the ``.pt`` bytes, so a damaged or swapped file is
refused instead of used.
"""

from __future__ import annotations

import hashlib
import io
import json
import os
from pathlib import Path
from typing import Any

import torch

from imubench.errors import InputError
from imubench.io import atomic_write_bytes, atomic_write_json

SCHEMA = "imubench.weights/1"


def provenance_path(weights: str | os.PathLike[str]) -> Path:
    """The provenance JSON that belongs to ``weights`` (same name, ``.json``)."""
    return Path(weights).with_suffix(".json")


def state_dict_bytes(state: dict[str, torch.Tensor]) -> bytes:
    """``state`` serialised as torch does (zip of tensors), in memory."""
    buf = io.BytesIO()
    torch.save({k: v.detach().cpu().contiguous() for k, v in state.items()}, buf)
    return buf.getvalue()


def save_weights(path: str | os.PathLike[str], state: dict[str, torch.Tensor], provenance: dict[str, Any]) -> Path:
    """Write ``state`` to ``path`` and ``provenance`` (plus schema and ``weights_sha256``) beside it, atomically."""
    data = state_dict_bytes(state)
    prov = {**provenance, "schema": SCHEMA, "weights_sha256": hashlib.sha256(data).hexdigest()}
    atomic_write_bytes(path, data)
    atomic_write_json(provenance_path(path), prov)
    return Path(path)


def read_provenance(path: str | os.PathLike[str]) -> dict[str, Any]:
    """The provenance of weights file ``path``; a clear error when it is missing or not ours."""
    prov_file = provenance_path(path)
    try:
        prov = json.loads(prov_file.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise InputError(
            f"weights {path}: its provenance file {prov_file} is missing (every weights file of a "
            "learned estimator has one; `imubench train` writes both)"
        ) from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as err:
        raise InputError(f"weights {path}: cannot read provenance {prov_file}: {err}") from None
    if not isinstance(prov, dict) or prov.get("schema") != SCHEMA:
        raise InputError(f"weights {path}: {prov_file} is not an imubench weights provenance (schema {SCHEMA!r})")
    return prov


def load_weights(path: str | os.PathLike[str]) -> tuple[dict[str, torch.Tensor], dict[str, Any]]:
    """``(state_dict, provenance)`` of ``path``, hash-checked, loaded with ``weights_only=True``."""
    path = Path(path)
    prov = read_provenance(path)
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise InputError(f"weights file {path} does not exist") from None
    except OSError as err:
        raise InputError(f"cannot read weights file {path}: {err.strerror or err}") from None
    digest = hashlib.sha256(data).hexdigest()
    if digest != prov.get("weights_sha256"):
        raise InputError(
            f"weights file {path} does not match its provenance (sha256 {digest[:12]}…, provenance "
            f"says {str(prov.get('weights_sha256'))[:12]}…): the file is damaged or was replaced"
        )
    try:
        state = torch.load(io.BytesIO(data), map_location="cpu", weights_only=True)
    except Exception as err:  # noqa: BLE001 - any unpickling refusal or corrupt zip is a bad file, one line
        raise InputError(f"weights file {path} is not a plain state_dict of tensors: {err}") from None
    if not isinstance(state, dict) or not all(isinstance(v, torch.Tensor) for v in state.values()):
        raise InputError(f"weights file {path} must hold a state_dict (names -> tensors)")
    bad = [k for k, v in state.items() if v.is_floating_point() and not bool(torch.isfinite(v).all())]
    if bad:  # else the first sign would be a NaN orientation, reported far from its cause
        more = f" and {len(bad) - 1} more tensors" if len(bad) > 1 else ""
        raise InputError(f"weights file {path} holds NaN or infinite values (in {bad[0]!r}{more}): the training "
                         "diverged")  # fmt: skip
    return state, prov
