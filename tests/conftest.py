"""Suite-wide collection order: the slow end-to-end tests go first.

With pytest-xdist (``make test`` runs ``pytest -n auto``) a test starts on whichever worker is
free. The quick demo alone takes about as long as half of the rest of the suite on two cores, so
started last it would run on one worker while the other idles; started first, the other worker
works through the short tests meanwhile (longest-first scheduling). Without xdist the order
changes nothing but which tests report first.
"""

from __future__ import annotations

import pytest


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    items.sort(key=lambda item: item.get_closest_marker("slow") is None)
