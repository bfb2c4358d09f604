"""Hypothesis profiles: under CI (``CI`` set, as ``.ci/run`` runs) every property test draws
the same examples on every run (``derandomize``), so that a submission's verdict does not
depend on chance; elsewhere the draws are new each run and keep exploring. A failing draw found
that way is added to its test as an ``@example``. ``--hypothesis-profile`` overrides either."""

import os

from hypothesis import settings

settings.register_profile("ci", derandomize=True, print_blob=True)
settings.register_profile("explore", print_blob=True)
settings.load_profile("ci" if os.environ.get("CI") else "explore")
