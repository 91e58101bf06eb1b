"""``python -m egonemo ...``: the same as the ``egonemo`` command."""

from __future__ import annotations

import sys

from egonemo.cli import main

sys.exit(main())
