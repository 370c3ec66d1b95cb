"""Dataset adapters (see :mod:`confbench.datasets.base`)."""
from .base import DATASETS, CheckReport, DatasetAdapter, dataset_names, get_dataset, register_dataset

#: ``confbench.datasets.get(name)`` / ``.names()``: the API spellings
get = get_dataset
names = dataset_names

__all__ = ["DATASETS", "CheckReport", "DatasetAdapter", "dataset_names", "get", "get_dataset", "names",
           "register_dataset"]
