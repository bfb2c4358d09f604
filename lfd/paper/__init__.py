"""What the book's pages need: one module per page (or pair of pages), plots and the glue helper.

The only floor that imports matplotlib and pandas; it imports :mod:`lfd`, :mod:`lfd.sim` and
:mod:`lfd.eval`, never :mod:`lfd.cli`.
"""
