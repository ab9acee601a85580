"""Dataset adapters: published formats -> normalized trials (see docs/datasets.md)."""
from .base import (
                   DataNotFoundError,
                   DatasetAdapter,
                   DatasetFormatError,
                   get_dataset,
                   list_datasets,
                   load_dataset,
                   register_dataset,
                   resolve_data_root,
)

__all__ = ["DataNotFoundError", "DatasetAdapter", "DatasetFormatError", "get_dataset", "list_datasets",
           "load_dataset", "register_dataset", "resolve_data_root"]
