"""csv_lines against its reference, Python's own repr of each float."""

import numpy as np
import pytest

from ftcanalysis._floattext import csv_lines


def _repr_lines(values):
    """The reference: each finite value as ``repr`` writes it, empty cells otherwise."""
    return "".join(",".join(repr(x) if np.isfinite(x) else "" for x in row) + "\n"
                   for row in np.asarray(values, dtype=np.float64).tolist())


def test_random_bit_patterns_are_written_as_repr_writes_them():
    """Every float64 bit pattern is equally likely (NaN, infinities and subnormals included)."""
    rng = np.random.default_rng(20261221)
    values = rng.integers(np.iinfo(np.int64).min, np.iinfo(np.int64).max, size=(40_000, 7),
                          dtype=np.int64, endpoint=True).view(np.float64)
    assert csv_lines(values) == _repr_lines(values)


def test_every_decimal_exponent_and_the_edges_of_each_notation():
    """Five values of each decade from 1e-323 to 1e307 and their negatives, and the values where
    repr's or orjson's notation changes (1e-5, 1e-4, 1e16, one-digit exponents)."""
    rng = np.random.default_rng(7)
    decades = np.concatenate([rng.uniform(1.0, 10.0, 5) * 10.0 ** k for k in range(-323, 308)])
    edges = [0.0, -0.0, 5e-324, 1e-7, 1e-6, 9e-7, 1e-5, 1.5e-5, 9.999999999999999e-05, 1e-4,
             0.00012, 1e15, 9.99e15, 1e16, 2.0 ** 53, 1e21, 1.7976931348623157e308, 1.0, 0.1]
    values = np.concatenate([decades, -decades, edges, np.negative(edges)]).reshape(-1, 1)
    assert csv_lines(values) == _repr_lines(values)


def test_trace_like_rows_non_finite_cells_and_shapes():
    t = np.arange(4001) * 0.01
    values = np.column_stack([t, np.sin(t) * 1e-5, np.full_like(t, np.nan), t * 1e20])
    values[7, 1] = np.inf
    text = csv_lines(values)
    assert text == _repr_lines(values)
    assert text.splitlines()[350].split(",")[:1] == ["3.5"]
    assert text.splitlines()[7].split(",")[1:3] == ["", ""]
    assert csv_lines(np.zeros((0, 3))) == "" and csv_lines(np.zeros((2, 0))) == "\n\n"
    with pytest.raises(ValueError, match="2-D"):
        csv_lines(np.zeros(3))
