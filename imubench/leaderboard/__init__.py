"""The leaderboard: entry files, honest submission, deterministic rendering (md, csv, json).

Modules: :mod:`~imubench.leaderboard.store` (boards, entry files, locked writes),
:mod:`~imubench.leaderboard.submit`, :mod:`~imubench.leaderboard.rows` (entries read into ranked rows),
:mod:`~imubench.leaderboard.render` (md, csv, json, LEADERBOARD.md), :mod:`~imubench.leaderboard.sections`
(the robustness section) and :mod:`~imubench.leaderboard.compare` (paired bootstrap comparison). Every public
name is importable from here, as it was when the leaderboard was one module.

Two boards, shown together by :func:`load_rows` and ``imubench leaderboard``:

- the **reference** board: the checkout's committed ``leaderboard/`` (``$IMUBENCH_REFERENCE_LEADERBOARD``
  overrides it; an empty value turns it off). Only the maintainer command ``imubench run-baselines
  --reference`` writes it; nothing a user runs does, so a clone stays clean.
- the **local** board, the user's own runs and submissions: the ``directory`` argument, else
  ``$IMUBENCH_LEADERBOARD``, else ``<data home>/leaderboard``.

Entries are result JSON files (see :mod:`imubench.results`) with an ``entry`` block, one per
estimator × version × dataset release::

    <board>/entries/<dataset>/<release folder>/<estimator>__<version>.json

Scores in entries are always computed by the suite (:func:`imubench.scoring.score_predictions`); a
submitter's numbers are never read. Writes are atomic and serialised by a file lock, so concurrent
submissions lose nothing.

Rendering rules: rows are grouped by dataset name, release (:mod:`imubench.data.release`: name, generator
version, scale, seed, hardware; the exact content hash is provenance) and split (trial-list hash) and ranked
only inside a group, by pooled QAD mean (lower is better), ties by name then version; reference and local
rows of one release share a table, local rows marked. A row whose dataset file did not match its release's
fingerprint is ranked apart, in a group titled with its content hash. Duplicate rule: one row per (release,
split hash, estimator, version, board); when several entry files carry that key the latest ``date`` wins,
ties broken by the larger content hash. Rows whose estimator was trained or tuned on the evaluated split
(``"<dataset>:<split>"``, ``"<dataset>"`` or ``"<dataset>:*"`` in ``trained_on``/``tuned_on``) are flagged †.
"""

from __future__ import annotations

from imubench.leaderboard.markdown import md_cell, number_cell
from imubench.leaderboard.render import (
    APART_TITLE,
    FORMATS,
    HEADER,
    MD_HEADERS,
    absent_baselines_markdown,
    format_overview,
    format_table,
    leaderboard,
    overview_apart,
    overview_key,
    overview_order,
    ranked_groups,
    render,
    write_markdown,
    write_markdown_locked,
)
from imubench.leaderboard.rows import (
    Row,
    board_dirs,
    load_entries,
    load_rows,
    rank_value,
    seeds_cell,
)
from imubench.leaderboard.store import (
    ENTRY_SCHEMA_VERSION,
    ENV_VAR,
    LOCAL,
    NAME_RE,
    REFERENCE,
    REFERENCE_ENV_VAR,
    SubmissionError,
    board_lock,
    conflict_message,
    content_sha256,
    entry_dict,
    entry_path,
    leaderboard_dir,
    prune_superseded,
    read_entry,
    reference_dir,
    release_key,
    require_reference_dir,
    write_entry,
    write_locked,
)
from imubench.leaderboard.submit import (
    SubmitOutcome,
    submit,
    validate_meta,
)

__all__ = [
    "APART_TITLE",
    "ENTRY_SCHEMA_VERSION",
    "ENV_VAR",
    "FORMATS",
    "HEADER",
    "LOCAL",
    "MD_HEADERS",
    "NAME_RE",
    "REFERENCE",
    "REFERENCE_ENV_VAR",
    "Row",
    "SubmissionError",
    "SubmitOutcome",
    "absent_baselines_markdown",
    "board_lock",
    "board_dirs",
    "conflict_message",
    "content_sha256",
    "entry_dict",
    "entry_path",
    "format_overview",
    "format_table",
    "leaderboard",
    "leaderboard_dir",
    "load_entries",
    "load_rows",
    "md_cell",
    "number_cell",
    "overview_apart",
    "overview_key",
    "overview_order",
    "prune_superseded",
    "rank_value",
    "ranked_groups",
    "read_entry",
    "reference_dir",
    "release_key",
    "require_reference_dir",
    "render",
    "seeds_cell",
    "submit",
    "validate_meta",
    "write_entry",
    "write_locked",
    "write_markdown",
    "write_markdown_locked",
]
