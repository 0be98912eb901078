"""Batch-first minimisation: each generation of candidates is one call of the objective.

scipy's differential evolution with ``vectorized=True`` hands the objective the whole
population at once, which is what the compiled simulator wants (one batch per generation, no
process per candidate). It needs no gradient (the objective has steps: a run survives or not),
keeps to a box, is seeded and deterministic, and is already a dependency; CMA-ES (the
``cmaes`` package) would do as well but adds one.
"""

import numpy as np

__all__ = ["minimise", "generation_size"]

#: Candidates per generation per free key (scipy's ``popsize``).
POPSIZE = 15


def generation_size(n_free, budget):
    """Candidates per generation for ``n_free`` keys within ``budget`` evaluations."""
    return n_free * max(1, min(POPSIZE, budget // (2 * n_free) or 1))


def minimise(objective, bounds, budget, seed=0):
    """Minimise ``objective`` over the box ``bounds`` within about ``budget`` evaluations.

    Parameters
    ----------
    objective : callable
        ``objective(Z) -> f`` with ``Z`` of shape ``(S, D)`` (one candidate per row, search
        coordinates) and ``f`` of shape ``(S,)``.
    bounds : sequence of (float, float)
        The box of each of the ``D`` coordinates.
    budget : int
        Most evaluations: whole generations of :func:`generation_size` candidates, the initial
        one (a Latin hypercube) included.
    seed : int

    Returns
    -------
    (numpy.ndarray, float)
        The best coordinates and their objective value.
    """
    from scipy.optimize import differential_evolution

    d = len(bounds)
    size = generation_size(d, budget)
    generations = max(1, budget // size)
    result = differential_evolution(
        lambda z: np.asarray(objective(np.asarray(z, dtype=float).T), dtype=float),
        bounds, popsize=size // d, maxiter=generations - 1, tol=0.0, atol=0.0,
        rng=np.random.default_rng(seed), polish=False, init="latinhypercube",
        updating="deferred", vectorized=True)
    return np.asarray(result.x, dtype=float), float(result.fun)
