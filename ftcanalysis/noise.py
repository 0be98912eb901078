"""Normal draws of the sensor and wind stages: one generator per run and stage, its state in an
array of the run (layer L2), so that no draw depends on anything but the run's seed.

The uniforms come from SplitMix64 (Steele, Lea and Flood, "Fast splittable pseudorandom number
generators", OOPSLA 2014): a 64-bit counter advanced by the golden-ratio increment and mixed to
its output. The normals come from the ziggurat method in Doornik's form (J. A. Doornik, "An
Improved Ziggurat Method to Generate Normal Random Samples", 2005; 128 blocks, the tail by
Marsaglia's method): one 64-bit draw gives the uniform (its high 53 bits) and the block (its low
7 bits), and about 99 % of the normals need nothing more. About 4 ns a normal, against about
37 ns for numba's ``np.random.standard_normal`` (Mersenne Twister and the polar method), whose
state is moreover shared by everything that runs in the thread.

A generator is its 64-bit counter: a ``uint64`` array of one element, ``np.zeros(1, np.uint64)``,
started by :func:`seed_generator`.
"""

import math

import numpy as np

from ._jit import njit

__all__ = ["STREAMS", "seed_generator", "uniform", "normal"]

#: Stream numbers of the stages: the same run seed gives each stage its own sequence.
STREAMS = {"sensors": 1, "wind": 2}
_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_M1, _M2 = np.uint64(0xBF58476D1CE4E5B9), np.uint64(0x94D049BB133111EB)
_S11, _S27, _S30, _S31 = np.uint64(11), np.uint64(27), np.uint64(30), np.uint64(31)
_BLOCK = np.uint64(0x7F)
_ULP53 = 2.0 ** -53


def _ziggurat_tables(blocks=128, r=3.442619855899, v=9.91256303526217e-3):
    """Doornik's ``s_adZigX`` (block edges, ``blocks + 1``) and ``s_adZigR`` (ratios of
    neighbouring edges) for the standard normal; ``r`` is where the tail starts and ``v`` the
    area of each block."""
    x = np.zeros(blocks + 1)
    f = math.exp(-0.5 * r * r)
    x[0], x[1] = v / f, r
    for i in range(2, blocks):
        x[i] = math.sqrt(-2.0 * math.log(v / x[i - 1] + f))
        f = math.exp(-0.5 * x[i] * x[i])
    return x, x[1:] / x[:-1]


_ZX, _ZR = _ziggurat_tables()
_TAIL = float(_ZX[1])


@njit(inline="always")
def _mix(z):
    z = (z ^ (z >> _S30)) * _M1
    z = (z ^ (z >> _S27)) * _M2
    return z ^ (z >> _S31)


@njit(internal=True)
def seed_generator(g, seed, stream):
    """Start generator ``g`` from a run's ``seed`` (a non-negative integer below 2**53) and a
    stage's ``stream`` (:data:`STREAMS`)."""
    g[0] = _mix(np.uint64(seed) * _GOLDEN + np.uint64(stream))


@njit(inline="always")
def _bits(g):
    g[0] += _GOLDEN
    return _mix(g[0])


@njit(inline="always")
def _unit(bits):
    return float((bits >> _S11) + np.uint64(1)) * _ULP53      # in (0, 1]


@njit(inline="always")
def uniform(g):
    """A uniform draw in (0, 1] (53 random bits)."""
    return _unit(_bits(g))


@njit(inline="always")
def normal(g):
    """A standard normal draw (ziggurat).

    Written with one exit (flags, no ``return`` inside the loops): two inlined draws with
    returns in their loops defeat numba's reference-count pruning, which then increfs and
    decrefs the arrays around them at every step of a kernel (tests/test_kernel_ir.py).
    """
    out = 0.0
    searching = True
    while searching:
        bits = _bits(g)
        u = 2.0 * _unit(bits) - 1.0
        i = int(bits & _BLOCK)
        if abs(u) < _ZR[i]:                  # inside the block's rectangle
            out = u * _ZX[i]
            searching = False
        elif i == 0:                         # the base block: the tail beyond _TAIL
            tail = True
            while tail:
                x = math.log(uniform(g)) / _TAIL
                y = math.log(uniform(g))
                if -2.0 * y >= x * x:
                    out = x - _TAIL if u < 0.0 else _TAIL - x
                    tail = False
            searching = False
        else:                                # the wedge: accept under the density
            x = u * _ZX[i]
            f0 = math.exp(-0.5 * (_ZX[i] * _ZX[i] - x * x))
            f1 = math.exp(-0.5 * (_ZX[i + 1] * _ZX[i + 1] - x * x))
            if f1 + uniform(g) * (f0 - f1) < 1.0:
                out = x
                searching = False
    return out
