"""What an analysis says when a valid but numerically extreme scenario breaks its numbers.

A mass of 1e-12 kg or a gain of 1e308 is valid input; the numbers derived from it can overflow,
lose their roots or make python-control find an algebraic loop. The analysis entry then says
``not computable (reason)`` and the analysis goes on.
"""

import numpy as np

__all__ = ["NOT_COMPUTABLE", "NUMERIC_ERRORS", "not_computable"]

NOT_COMPUTABLE = "not computable"
#: Exceptions of numbers that broke: overflow, a root finder without a sign change, eigenvalues
#: of non-finite matrices; python-control's "algebraic loop detected" (a RuntimeError) when a
#: direct term overflows.
NUMERIC_ERRORS = (ValueError, ArithmeticError, np.linalg.LinAlgError, RuntimeError)


def not_computable(exc):
    """``"not computable (reason)"`` for an exception of :data:`NUMERIC_ERRORS`, one line."""
    text = " ".join(str(exc).split())
    text = (text[:100] + "...") if len(text) > 100 else text or type(exc).__name__
    return f"{NOT_COMPUTABLE} ({text})"
