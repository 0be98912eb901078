"""JSON as the toolkit writes it: sorted keys, two-space indent, strict (no NaN / Infinity).

Non-finite floats become ``null``; the documents say per key what ``null`` means (a metric that
does not apply, an infinite margin, a range that does not end).
"""

import json
import math

__all__ = ["plain", "dumps"]


def plain(doc):
    """``doc`` with every non-finite float replaced by None and NumPy scalars made Python."""
    if isinstance(doc, dict):
        return {str(k): plain(v) for k, v in doc.items()}
    if isinstance(doc, (list, tuple)):
        return [plain(v) for v in doc]
    if isinstance(doc, bool) or doc is None or isinstance(doc, str):
        return doc
    if hasattr(doc, "item"):        # NumPy scalar
        doc = doc.item()
    if isinstance(doc, float) and not math.isfinite(doc):
        return None
    return doc


def dumps(doc):
    """Strict JSON text of ``doc`` (ends with a newline)."""
    return json.dumps(plain(doc), indent=2, sort_keys=True, allow_nan=False) + "\n"
