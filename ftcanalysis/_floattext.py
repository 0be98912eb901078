"""Floats as text, fast: the rows of a float array as CSV lines in Python's ``repr`` form.

A report writes about 3.4 million trace values (fifteen runs of 4,001 rows and 57 columns);
Python's ``repr`` of each took 1.1-1.4 us on the 2-core machines this toolkit is measured on,
about a fifth of a cold report's CPU. orjson (Rust; shortest round-trip digits, as ``repr``)
formats them at about 60-85 ns a value. Its notation differs from ``repr``'s in two places,
which :func:`csv_lines` rewrites on the whole text: a value of magnitude in [1e-5, 1e-4) is a
decimal (``0.000012``, ``repr``: ``1.2e-05``), and a one-digit negative exponent has no leading
zero (``1e-7``, ``repr``: ``1e-07``). The text is then byte for byte ``repr``'s
(``tests/test_floattext.py`` compares the two on random bit patterns of every exponent).
"""

import re

import numpy as np
import orjson

__all__ = ["csv_lines"]

# a decimal of magnitude in [1e-5, 1e-4): four zeros after the point, then the digits (the
# patterns begin with a literal, which the regular expression engine searches for quickly)
_DECIMAL = re.compile(rb"0\.0000([1-9])(\d*)")
_ONE_DIGIT_EXPONENT = re.compile(rb"e-(\d)(?!\d)")


def _exponent_form(m):
    if m.start() > 0 and m.string[m.start() - 1] in b"0123456789.":   # inside another number
        return m.group(0)
    first, rest = m.groups()
    return first + (b"." + rest if rest else b"") + b"e-05"


def csv_lines(values):
    """The rows of ``values`` as CSV lines, each ending in a newline.

    Parameters
    ----------
    values : array_like, shape (rows, columns)
        Floats (converted to float64).

    Returns
    -------
    str
        Each finite value as ``repr`` writes it (the shortest form that reads back to the same
        float), an empty cell where a value is NaN or infinite; ``""`` for no rows.
    """
    values = np.ascontiguousarray(values, dtype=np.float64)
    if values.ndim != 2:
        raise ValueError(f"csv_lines needs a 2-D array, not one of shape {values.shape}")
    if values.shape[0] == 0:
        return ""
    if values.shape[1] == 0:
        return "\n" * values.shape[0]
    text = orjson.dumps(values, option=orjson.OPT_SERIALIZE_NUMPY)   # b"[[a,b],[c,d]]"
    text = text[2:-2].replace(b"],[", b"\n").replace(b"null", b"")
    text = _ONE_DIGIT_EXPONENT.sub(rb"e-0\1", _DECIMAL.sub(_exponent_form, text))
    return text.decode("ascii") + "\n"
