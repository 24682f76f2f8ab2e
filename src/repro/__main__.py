"""``python -m repro``: the same command tree as ``repro``."""

import sys

from repro.interfaces.cli import main

sys.exit(main())
