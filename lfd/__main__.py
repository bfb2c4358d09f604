"""``python -m lfd``: the same as the ``lfd`` command (:func:`lfd.cli.main`)."""

import sys

from lfd.cli import main

sys.exit(main())
