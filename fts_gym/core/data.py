"""The package's own data files (``fts_gym/data/``), read through :mod:`importlib.resources`.

Hyperparameters, tuned gains, committed policies and datasets ship inside the package, so an
installed wheel reads them from wherever it is installed, training included.
"""

from __future__ import annotations

from importlib import resources
from pathlib import Path

#: The data folder's name inside the package.
DATA_FOLDER = "data"


def data_path(*parts: str) -> Path:
    """The path of ``fts_gym/data/<parts...>`` in the installed package (a file or a folder).

    The package is installed as files (a wheel or an editable install, never a zip), so the
    resource is a real path that NumPy, h5py and Minari can open.
    """
    root = resources.files("fts_gym").joinpath(DATA_FOLDER, *parts)
    return Path(str(root))
