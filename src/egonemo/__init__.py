"""egonemo: maps of pedestrian dynamics from one egocentric 3D LiDAR scan (EgoNeMo).

The public API is listed in ``__all__``; see the README for a tour.
"""

from __future__ import annotations

from importlib.metadata import PackageNotFoundError, version

from egonemo.config import ConfigError, load_config
from egonemo.errors import DataError, EgonemoError
from egonemo.mixture import SWGMM, Modes
from egonemo.predict import predict_trajectories
from egonemo.predict.baselines import cliff_lhmp, constant_velocity

try:
    __version__ = version("egonemo")
except PackageNotFoundError:  # running from a source tree that is not installed
    __version__ = "0+unknown"

__all__ = [
    "SWGMM",
    "ConfigError",
    "DataError",
    "EgonemoError",
    "Modes",
    "__version__",
    "cliff_lhmp",
    "constant_velocity",
    "load_config",
    "predict_trajectories",
]
