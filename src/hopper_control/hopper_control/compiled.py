"""The control law's and the estimator's plain functions compiled with numba, from their own
source: a function's globals that name other plain functions are replaced by their compiled
versions, so the modules of the law stay free of numba and run as Python too (the reference
the compiled path is tested against)."""

from __future__ import annotations

import types

from numba import njit


def compiled(fn, cache: bool = False, **subs):
    """``fn`` compiled (numba's nopython mode), the globals named in ``subs`` replaced by
    them. ``cache``: kept in numba's cache beside the source, for an entry point (a function
    compiled with one set of replacements only: the cache knows it by its name)."""
    g = dict(fn.__globals__)
    g.update(subs)
    f = types.FunctionType(fn.__code__, g, fn.__name__, fn.__defaults__, fn.__closure__)
    f.__qualname__ = fn.__qualname__
    return njit(cache=cache)(f)


def warm():
    """Compile the estimator's period and the controller's law into the cache (set-up does
    this once, so the first period of a node is not a compilation)."""
    import numpy as np

    from hopper_description.model import HopperModel
    from hopper_description.parameters import default_params

    from .controller import Profile, compiled_law
    from .estimator import PhaseEstimator

    est = PhaseEstimator(HopperModel(default_params("double")))
    est.reset(np.zeros(6))
    est.update(1e-3, np.zeros(3), np.zeros(3), 0.0)
    grid = np.zeros(4)
    profile = Profile(1e-3, grid, grid, grid, 3e-3, 0.0, 1e-3, 0.0, 0.0, 0.0, 0.0, 1e-3, 1.0)
    compiled_law()(0.0, False, 0.0, 0.5, 0.0, 0.0, 0.0, 0.0, 1e-3, True, profile)


if __name__ == "__main__":
    warm()
