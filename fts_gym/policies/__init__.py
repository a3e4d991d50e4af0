"""Trained policies as weights-only data (JSON + npz), evaluated in NumPy: no torch, no pickle.

Imports only NumPy (and SciPy for one activation). The format and the loader:
:mod:`fts_gym.policies.pretrained`; the exporter (torch) is
:func:`fts_gym.training.export.export_run`.
"""

from fts_gym.policies.pretrained import (
    ACTIVATIONS,
    FORMAT,
    PretrainedPolicy,
    load_shipped,
    policies_dir,
    shipped_policies,
)

__all__ = ["ACTIVATIONS", "FORMAT", "PretrainedPolicy", "load_shipped", "policies_dir", "shipped_policies"]
