"""``python -m quadmanip``: the command line of :mod:`quadmanip.cli`."""

import sys

from .cli import main

sys.exit(main())
