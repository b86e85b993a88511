"""``python -m omnimpc.cli``: the same as the ``omnimpc`` command."""

import sys

from . import main

sys.exit(main())
