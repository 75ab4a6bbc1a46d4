"""``python -m orthosis``: the ``orthosis`` command."""

import sys

from orthosis.cli import main

sys.exit(main())
