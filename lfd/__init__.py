"""lfd: learning forceful manipulation skills from multi-modal demonstrations.

A replication of Le, Guo, van Duijkeren, Rozo, Krug, Kupcsik, Buerger, "Learning Forceful
Manipulation Skills from Multi-modal Human Demonstrations", IROS 2021.

Layers (dependencies point downwards only):

- ``lfd.skill``, ``lfd.execution``, ``lfd.eval.baselines``: the paper's method and its baselines
- ``lfd.attractor``, ``lfd.stiffness``: Sec. V-A of the paper
- ``lfd.tphsmm``, ``lfd.viterbi``, ``lfd.lqt``: Sec. III and trajectory retrieval
- ``lfd.manifolds``, ``lfd.gaussians``, ``lfd.frames``: the math floor
- ``lfd.sim``: the MuJoCo workcell (knows nothing of learning)
"""

__version__ = "0.1.0"


def load_demos(path):
    """Load demonstrations from a directory or file (see :func:`lfd.demo.load_demos`)."""
    from lfd.demo import load_demos as _load

    return _load(path)
