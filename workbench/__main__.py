"""``python -m workbench``: the same as the ``fiberbond`` console script."""

import sys

from workbench.cli import main

sys.exit(main())
