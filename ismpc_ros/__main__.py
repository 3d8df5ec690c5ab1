"""``python -m ismpc_ros``: see :mod:`ismpc_ros.cli`."""

import sys

from .cli import main

sys.exit(main())
