"""``python -m lfd``: runs the command line (``lfd.cli``) as a program, exactly as
``python -m lfd.cli`` or the ``lfd`` command does.

It runs the ``lfd.cli`` package's ``__main__`` rather than importing its API, so the library's
root depends on no floor above it (the layout rule, ``tests/test_layout.py``).
"""

import runpy

runpy.run_module("lfd.cli", run_name="__main__", alter_sys=True)
