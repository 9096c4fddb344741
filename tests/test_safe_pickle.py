"""The restricted unpickler: the CIP parser's pickled npz is read, and nothing a pickle names ever runs."""

from __future__ import annotations

import io
import os
import pickle
import subprocess
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from cip_fixtures import build_cip_fixture, write_hipose_npz

from imubench.data import Dataset
from imubench.data.importers.cip import import_cip
from imubench.data.importers.cip_common import CIPFormatError
from imubench.safe_pickle import UnsafePickleError, restricted_load


class Call:
    """A pickle that calls ``fn(*args)`` when loaded by a plain unpickler."""

    def __init__(self, fn: Any, *args: Any) -> None:
        self.fn, self.args = fn, args

    def __reduce__(self) -> tuple[Any, ...]:
        return (self.fn, self.args)


def test_plain_arrays_in_containers_are_rebuilt_exactly() -> None:
    value = {"s01": {"walk": {"1": np.arange(12, dtype=np.float32).reshape(3, 2, 2)}}, "n": [1, 2.5, "x"],
             "t": (np.float64(3.5), {1, 2}), "o": np.array([{"a": 1}], dtype=object)}  # fmt: skip
    for protocol in (2, 3, 5):
        out = restricted_load(pickle.dumps(value, protocol=protocol), max_bytes=10_000)
        assert np.array_equal(out["s01"]["walk"]["1"], value["s01"]["walk"]["1"])
        assert out["s01"]["walk"]["1"].dtype == np.float32 and out["n"] == [1, 2.5, "x"]
        assert out["t"][0] == 3.5 and out["t"][1] == {1, 2} and out["o"][0] == {"a": 1}


@pytest.mark.parametrize(("fn", "args", "name"), [
    (os.system, ("touch {marker}",), "system"),
    (eval, ("open({marker!r}, 'w')",), "builtins.eval"),
    (exec, ("open({marker!r}, 'w')",), "builtins.exec"),
    (subprocess.Popen, (["touch", "{marker}"],), "subprocess.Popen"),
    (open, ("{marker}", "w"), "open"),
    (getattr, ("text", "upper"), "builtins.getattr"),
])  # fmt: skip
def test_every_other_global_is_refused_before_it_runs(tmp_path: Path, fn: Any, args: tuple, name: str) -> None:
    marker = str(tmp_path / "pwned")
    payload = pickle.dumps({"x": [Call(fn, *(a.format(marker=marker) if isinstance(a, str) else
                                            [b.format(marker=marker) for b in a] if isinstance(a, list) else a
                                            for a in args))]})  # fmt: skip
    with pytest.raises(UnsafePickleError, match=f"refused global .*{name}"):
        restricted_load(payload, max_bytes=10_000)
    assert not Path(marker).exists()


def test_allocation_is_bounded() -> None:
    from numpy._core.multiarray import _reconstruct

    forged = pickle.dumps(Call(_reconstruct, np.ndarray, (10**12,), "f8"))
    with pytest.raises(UnsafePickleError, match="refused an array of 8000000000000 bytes"):
        restricted_load(forged, max_bytes=1_000_000)
    with pytest.raises(UnsafePickleError, match="refused global numpy.matrix"):  # only ndarray is ever rebuilt
        restricted_load(pickle.dumps(Call(_reconstruct, np.matrix, (1,), "f8")), max_bytes=100)


def test_garbage_is_a_clear_error() -> None:
    with pytest.raises(ValueError, match="not a readable pickle"):
        restricted_load(b"\x80\x04not a pickle", max_bytes=100)
    with pytest.raises(ValueError, match="not a readable pickle"):
        restricted_load(io.BytesIO(b""), max_bytes=100)


def test_the_parsers_pickled_npz_imports_like_the_pickle_free_one(tmp_path: Path) -> None:
    fx = build_cip_fixture(tmp_path / "cip", "ergowear", n_subjects=2)
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    plain = write_hipose_npz(tmp_path / "a" / "ErgowearDataset.npz", "ergowear", fx.truth)
    pickled = write_hipose_npz(tmp_path / "b" / "ErgowearDataset.npz", "ergowear", fx.truth, pickled=True)
    a = Dataset(import_cip("ergowear", plain, dest=tmp_path / "a.h5", progress=False).dest)
    b = Dataset(import_cip("ergowear", pickled, dest=tmp_path / "b.h5", progress=False).dest)
    assert a.sha256 == b.sha256 and a.splits == b.splits


def test_a_forged_member_of_the_parsers_layout_is_one_line(tmp_path: Path) -> None:
    marker = tmp_path / "pwned"
    npz = tmp_path / "ErgowearDataset.npz"
    np.savez(npz, imus_acc=np.array({"s": {"q": {"1": Call(os.system, f"touch {marker}")}}}, dtype=object))
    with pytest.raises(CIPFormatError, match=r"key 'imus_acc': refused global (posix|os)\.system.*nothing was run"):
        import_cip("ergowear", npz, dest=tmp_path / "out.h5", progress=False)
    assert not marker.exists() and not (tmp_path / "out.h5").exists()
