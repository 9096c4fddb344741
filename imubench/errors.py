"""The errors a user can cause, in one hierarchy.

Every error that bad input, a missing file or the operating system can cause derives from
:class:`ImubenchError`; the CLI prints those as one line (``error: ...``) and exits with code 2. Any other
exception is a bug in imubench or in an estimator and keeps its traceback. Each class also derives from the
builtin a caller would catch without knowing imubench (``KeyError`` for an unknown name, ``ValueError``
for bad content, ``OSError`` for a file system failure), so ``except KeyError`` keeps working.
"""

from __future__ import annotations

import difflib
from collections.abc import Iterable


class ImubenchError(Exception):
    """Base of every error a user can cause (bad input, a missing dataset, a full disk); never a bug."""

    def __str__(self) -> str:
        # KeyError's str() is the repr of its argument (quotes and escaped newlines); a message reads better.
        return str(self.args[0]) if self.args else ""


def did_you_mean(name: object, choices: Iterable[str], n: int = 3, cutoff: float = 0.5) -> str:
    """``" Did you mean 'a', 'b'?"`` for the closest of ``choices`` to ``name``, or ``""`` when none is close.

    The one close-match helper of the suite (registry, catalog, env, CLI).
    """
    close = difflib.get_close_matches(str(name), [str(c) for c in choices], n=n, cutoff=cutoff)
    return f" Did you mean {', '.join(map(repr, close))}?" if close else ""


class UnknownNameError(ImubenchError, KeyError):
    """A name (estimator, dataset, trial, split, segment, parameter, ...) is not known.

    Build it with :meth:`of` so the message suggests close names: ``UnknownNameError.of("estimator",
    "madgwik", known, hint="Run `imubench estimators` to list them.")`` reads ``unknown estimator 'madgwik'.
    Did you mean 'madgwick-imu', 'madgwick-marg'? Run ...``.
    """

    kind: str = ""
    name: object = None
    choices: tuple[str, ...] = ()

    @classmethod
    def of(cls, kind: str, name: object, choices: Iterable[str] = (), hint: str = "") -> UnknownNameError:
        choices = tuple(str(c) for c in choices)
        message = f"unknown {kind} {str(name)!r}." + did_you_mean(name, choices)
        err = cls(message + (f" {hint}" if hint else ""))
        err.kind, err.name, err.choices = kind, name, choices
        return err


class ProblemsError(ImubenchError, ValueError):
    """Input with one or more problems, all collected before raising; ``problems`` lists them.

    The message is ``"<source>: N problem(s):"`` followed by one indented line per problem (a single
    problem stays on one line), so a user fixes everything in one round.
    """

    headline = "problem(s)"

    def __init__(self, problems: Iterable[str], source: str = "input") -> None:
        self.problems = [str(p) for p in problems]
        self.source = source
        super().__init__(self.format())

    def format(self) -> str:
        if len(self.problems) == 1:
            return f"{self.source}: {self.problems[0]}"
        lines = "\n".join(f"  - {p}" for p in self.problems)
        return f"{self.source}: {len(self.problems)} {self.headline}:\n{lines}"


class InputError(ImubenchError, ValueError):
    """A single bad value (an option, a parameter, a file's content); the message says what was expected."""


class MissingFileError(ImubenchError, FileNotFoundError):
    """A file or folder the user named (or the suite expects) does not exist; the message says which."""


class ParameterError(InputError, TypeError):
    """An estimator or command was given a parameter it does not take, or one of the wrong type."""


class StorageError(ImubenchError, OSError):
    """The operating system refused a read or write (read-only or full disk, a name too long, a file where a
    folder should be); the message names the path and what failed."""


def storage_error(err: OSError, action: str, path: object) -> StorageError:
    """A :class:`StorageError` for ``err`` raised while ``action`` (e.g. ``"write"``) on ``path``."""
    why = err.strerror or type(err).__name__
    out = StorageError(f"cannot {action} {path}: {why}")
    out.errno = err.errno
    return out
