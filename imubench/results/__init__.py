"""Results: identity records, predictions files, the result schema and its printed form.

One module per job: :mod:`~imubench.results.identity` (dataset/split/predictions identity, JSON values),
:mod:`~imubench.results.predictions` (the HDF5 predictions format), :mod:`~imubench.results.schema` (the
result JSON and its validator), :mod:`~imubench.results.text` (what ``evaluate`` prints). Scoring itself
lives in :mod:`imubench.scoring`, the one scorer the env, ``evaluate`` and ``submit`` share.
"""

from imubench.results.identity import (
    CONVENTION,
    dataset_record,
    jsonable,
    predictions_sha256,
    split_record,
    split_sha256,
)
from imubench.results.predictions import (
    MAX_PREDICTIONS_BYTES,
    PREDICTIONS_FORMAT,
    Predictions,
    expected_shapes,
    read_job_records,
    read_predictions,
    stored_sha256,
    write_predictions,
)
from imubench.results.schema import (
    SCHEMA_VERSION,
    Result,
    ResultSchemaError,
    extra_training_problems,
    seeds_problems,
    validate_result,
)
from imubench.results.text import format_result
from imubench.scoring import PREDICTIONS_DTYPE, ZERO_NORM, PredictionsError, score_predictions

__all__ = [
    "CONVENTION", "MAX_PREDICTIONS_BYTES", "PREDICTIONS_DTYPE", "PREDICTIONS_FORMAT", "SCHEMA_VERSION", "ZERO_NORM",
    "Predictions", "PredictionsError", "Result", "ResultSchemaError", "dataset_record", "expected_shapes",
    "extra_training_problems", "format_result", "jsonable", "predictions_sha256", "read_job_records",
    "read_predictions", "score_predictions", "seeds_problems", "split_record", "split_sha256", "stored_sha256",
    "validate_result", "write_predictions",
]  # fmt: skip
