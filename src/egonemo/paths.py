"""Where egonemo keeps downloaded data, caches and runs.

Defaults follow the platform's conventions (through ``platformdirs``); the environment
variables ``EGONEMO_DATA_DIR`` and ``EGONEMO_CACHE_DIR`` override them.
"""

from __future__ import annotations

import os
from pathlib import Path

import platformdirs


def data_dir() -> Path:
    """Folder for datasets (``$EGONEMO_DATA_DIR`` or the user data folder)."""
    return Path(os.environ.get("EGONEMO_DATA_DIR") or platformdirs.user_data_dir("egonemo"))


def cache_dir() -> Path:
    """Folder for preprocessed caches (``$EGONEMO_CACHE_DIR`` or the user cache folder)."""
    return Path(os.environ.get("EGONEMO_CACHE_DIR") or platformdirs.user_cache_dir("egonemo"))
