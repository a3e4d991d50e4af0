"""Expert datasets in Minari's format: collecting them from the experts, reading them, the committed ones.

:mod:`fts_gym.datasets.collection` rolls out an expert and writes a Minari dataset, and reads
transitions back for behaviour cloning; :mod:`fts_gym.datasets.files` holds the committed datasets
(package data) and their compact file form. Minari and h5py are the ``data`` extra, imported when a
dataset is written or opened.
"""

from fts_gym.datasets.collection import (
    GAIN_SOURCES,
    LABEL_KEY,
    Transitions,
    collect_expert_dataset,
    dataset_id_for,
    datasets_root,
    discounted_returns,
    load_transitions,
    open_dataset,
    resolve_gains,
)
from fts_gym.datasets.files import COMMITTED_ROOT, committed_data_dir, compress_hdf5

__all__ = [
    "COMMITTED_ROOT",
    "GAIN_SOURCES",
    "LABEL_KEY",
    "Transitions",
    "collect_expert_dataset",
    "committed_data_dir",
    "compress_hdf5",
    "dataset_id_for",
    "datasets_root",
    "discounted_returns",
    "load_transitions",
    "open_dataset",
    "resolve_gains",
]
