"""Dataset adapters (see :mod:`confbench.datasets.base`)."""
from .base import DATASETS, CheckReport, DatasetAdapter, dataset_names, get_dataset, register_dataset

__all__ = ["DATASETS", "CheckReport", "DatasetAdapter", "dataset_names", "get_dataset", "register_dataset"]
