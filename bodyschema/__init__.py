"""bodyschema: a robot learns its own kinematic model from 3-D observations of its hand.

Data flow: robots → observations → estimators ⇄ selectors → metrics → results (CSV) → figures.
``from bodyschema import Learner, robots`` gives the API for a robot loop.
"""

from bodyschema.numerics import pin_kernels

pin_kernels()  # first, before numpy loads OpenBLAS: the same bytes on every x86-64 host (bodyschema.numerics)

__version__ = "0.1.0"
__all__ = ["Learner", "robots"]


def __getattr__(name):
    # Lazy: `import bodyschema.body.kinematics` stays light; the Learner pulls in the runner's stack.
    if name == "Learner":
        from bodyschema.learner import Learner

        return Learner
    if name == "robots":
        import importlib

        return importlib.import_module("bodyschema.robots")
    raise AttributeError(f"module 'bodyschema' has no attribute {name!r}")
