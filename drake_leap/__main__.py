"""``python -m drake_leap`` is the ``drake-leap`` command."""

import sys

from drake_leap.cli import main

sys.exit(main())
