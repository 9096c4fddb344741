"""Datasets: the Trial record, the canonical HDF5 format, the catalog, importers and the simulator."""

from imubench.data.catalog import DATASETS, DatasetNotFoundError, dataset_path, load_dataset
from imubench.data.dataset import Dataset
from imubench.data.format import DatasetFormatError, DatasetMeta, DatasetWriter
from imubench.data.trial import Trial, TrialValidationError

__all__ = [
    "DATASETS",
    "Dataset",
    "DatasetFormatError",
    "DatasetMeta",
    "DatasetNotFoundError",
    "DatasetWriter",
    "Trial",
    "TrialValidationError",
    "dataset_path",
    "load_dataset",
]
