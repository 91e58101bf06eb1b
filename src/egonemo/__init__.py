"""egonemo: maps of pedestrian dynamics from one egocentric 3D LiDAR scan (EgoNeMo).

The public API is listed in ``__all__``; see the README for a tour.
"""

from __future__ import annotations

from importlib.metadata import PackageNotFoundError, version

from egonemo.config import ConfigError, load_config
from egonemo.data.cliff import load_cliff_map
from egonemo.data.jrdb import load_sequence
from egonemo.data.sit import load_sit_sequence
from egonemo.data.trajectories import load_trajectory_csv
from egonemo.errors import DataError, EgonemoError
from egonemo.mixture import SWGMM, Modes
from egonemo.model.estimator import MoDEstimator

try:
    __version__ = version("egonemo")
except PackageNotFoundError:  # running from a source tree that is not installed
    __version__ = "0+unknown"

__all__ = [
    "SWGMM",
    "ConfigError",
    "DataError",
    "EgonemoError",
    "MoDEstimator",
    "Modes",
    "__version__",
    "load_cliff_map",
    "load_config",
    "load_sequence",
    "load_sit_sequence",
    "load_trajectory_csv",
]
