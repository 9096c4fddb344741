"""A restricted, code-free reader of pickled data: numpy arrays inside plain containers, nothing else.

Unpickling runs whatever callable a file names, so the suite never gives a file it did not write to the standard
unpickler. :func:`restricted_load` reads a pickle with an unpickler whose ``find_class`` admits only what a nested dict
of numpy arrays needs — numpy's array reconstruction (``_reconstruct``, ``_frombuffer``, ``ndarray``, ``dtype``,
``scalar``) and
the builtin containers the pickle protocol names (``set``, ``frozenset``, ``OrderedDict``; ``_codecs.encode`` for
protocol-2 bytes) — and refuses every other global (``os.system``, ``builtins.eval``, ``subprocess.Popen``, any
class or function) with an :class:`UnsafePickleError` naming it, before it is called. Dicts, lists, tuples,
strings and numbers need no global at all. Allocation is bounded: an array reconstruction larger than the
caller's byte budget is refused before memory is reserved, and array data must be present in the stream.
"""

from __future__ import annotations

import importlib
import io
import pickle
import warnings
from typing import IO, Any

import numpy as np

from imubench.errors import InputError

#: ``(module, name)`` globals a pickle of numpy arrays in plain containers may name (numpy 1.x and 2.x spellings).
ALLOWED_GLOBALS: frozenset[tuple[str, str]] = frozenset({
    ("numpy.core.multiarray", "_reconstruct"), ("numpy._core.multiarray", "_reconstruct"),
    ("numpy.core.multiarray", "scalar"), ("numpy._core.multiarray", "scalar"),
    ("numpy.core.numeric", "_frombuffer"), ("numpy._core.numeric", "_frombuffer"),  # protocol 5: data in the stream
    ("numpy", "ndarray"), ("numpy", "dtype"),
    ("builtins", "set"), ("builtins", "frozenset"), ("collections", "OrderedDict"),
    ("_codecs", "encode"),
})  # fmt: skip


class UnsafePickleError(InputError):
    """A pickle names a global outside :data:`ALLOWED_GLOBALS`, or asks for more memory than allowed."""


class RestrictedUnpickler(pickle.Unpickler):
    """An unpickler that only rebuilds numpy arrays and plain containers (see the module docstring)."""

    def __init__(self, file: IO[bytes], max_bytes: int) -> None:
        super().__init__(file)
        self.max_bytes = int(max_bytes)

    def find_class(self, module: str, name: str) -> Any:
        module = "builtins" if module == "__builtin__" else module  # protocol 2 spells builtins the Python 2 way
        if (module, name) not in ALLOWED_GLOBALS:
            raise UnsafePickleError(f"refused global {module}.{name}: a pickle here may only hold numpy arrays in "
                                    "plain containers; nothing it names is ever called")  # fmt: skip
        with warnings.catch_warnings():  # numpy 2 warns on the numpy.core spelling; the object is the same
            warnings.simplefilter("ignore", DeprecationWarning)
            target = getattr(importlib.import_module(module), name)
        if name == "_reconstruct":
            return self._bounded(target)
        return target

    def persistent_load(self, pid: Any) -> Any:
        raise UnsafePickleError("refused a persistent reference: a pickle here may only hold numpy arrays")

    def _bounded(self, reconstruct: Any) -> Any:
        budget = self.max_bytes

        def bounded(subtype: Any, shape: Any, dtype: Any) -> Any:
            if subtype is not np.ndarray:
                raise UnsafePickleError(f"refused array subtype {subtype!r}: only numpy.ndarray is rebuilt")
            size = int(np.prod(np.asarray(shape, dtype=np.int64))) * np.dtype(dtype).itemsize
            if size > budget:
                raise UnsafePickleError(f"refused an array of {size} bytes: more than the {budget} bytes allowed")
            return reconstruct(subtype, shape, dtype)

        return bounded


def restricted_load(file: IO[bytes] | bytes, max_bytes: int) -> Any:
    """The object pickled in ``file`` (a binary stream or bytes), rebuilt by :class:`RestrictedUnpickler`;
    ``max_bytes`` bounds any single array it reconstructs. Raises :class:`UnsafePickleError` (a refused global)
    or :class:`~imubench.errors.InputError` (a stream that is not a pickle)."""
    stream = io.BytesIO(file) if isinstance(file, bytes | bytearray) else file
    try:
        return RestrictedUnpickler(stream, max_bytes).load()
    except UnsafePickleError:
        raise
    except (pickle.UnpicklingError, EOFError, ValueError, TypeError, AttributeError, MemoryError) as err:
        raise InputError(f"not a readable pickle of arrays ({type(err).__name__}: {err})") from None
