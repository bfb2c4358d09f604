"""Evaluation floor: the method registry, baselines, ablation variants, seeded trials, sweeps.

Imports the core (:mod:`lfd`) and the workcell (:mod:`lfd.sim`), never :mod:`lfd.paper` or
:mod:`lfd.cli`.
"""
