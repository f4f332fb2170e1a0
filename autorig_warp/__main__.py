"""``python -m autorig_warp`` is the ``autorig`` command."""

import sys

from .cli import main

sys.exit(main())
