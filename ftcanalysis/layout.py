"""Named layouts of the flat float64 vectors handed to compiled code (layer L0).

A :class:`Layout` is declared once, from a list of names or from a parameter dataclass, and
everything else follows from it: the index of a name (``layout["mass"]``), the constants that
compiled code indexes with (``layout.at.mass``, a named tuple numba reads as compile-time
constants), the packing of a dataclass instance into a vector, and the column names of traces and
tables. No vector of the toolkit is indexed by a bare number outside the module that declares its
layout.
"""

import dataclasses
import functools
import types
import typing

import numpy as np

__all__ = ["Layout"]


class Layout:
    """An ordered set of names, each the index of one float64 slot of a vector.

    Parameters
    ----------
    names : sequence of str
        Slot names, unique; each must be a Python identifier so that compiled code can use
        ``layout.at.<name>``.

    Attributes
    ----------
    names : tuple of str
    size : int
    at : module
        ``at.<name>`` is the index of ``name`` (use it inside ``@njit`` functions). It is a
        module object, because numba reads a module's integer attributes as compile-time
        constants at no cost (a named tuple costs about 2 ms of compilation per use).
    """

    def __init__(self, names):
        names = tuple(names)
        if len(set(names)) != len(names):
            dup = sorted({n for n in names if names.count(n) > 1})
            raise ValueError(f"layout names must be unique (repeated: {', '.join(dup)})")
        bad = [n for n in names if not n.isidentifier()]
        if bad:
            raise ValueError(f"layout names must be identifiers (got {', '.join(map(repr, bad))})")
        self.names = names
        self.size = len(names)
        self._index = {n: i for i, n in enumerate(names)}
        self.at = types.ModuleType("ftcanalysis.layout.at")
        for i, n in enumerate(names):
            setattr(self.at, n, i)
        self._converters = None     # per slot, for layouts of dataclasses (Layout.of)

    def __len__(self):
        return self.size

    def __iter__(self):
        return iter(self.names)

    def __contains__(self, name):
        return name in self._index

    def __getitem__(self, name):
        try:
            return self._index[name]
        except KeyError:
            raise KeyError(f"{name!r} is not in the layout ({', '.join(self.names)})") from None

    def __add__(self, other):
        out = Layout(self.names + tuple(other.names))
        if self._converters is not None and other._converters is not None:
            out._converters = self._converters + other._converters
        return out

    def __eq__(self, other):
        return isinstance(other, Layout) and self.names == other.names

    def __hash__(self):
        return hash(self.names)

    def __repr__(self):
        return f"Layout({list(self.names)!r})"

    def block(self, prefix):
        """Indices of the names that start with ``prefix`` (in order), as a tuple of ints."""
        return tuple(i for i, n in enumerate(self.names) if n.startswith(prefix))

    @classmethod
    def of(cls, datacls, prefix=""):
        """Layout of a (nested) parameter dataclass, flattened in declaration order.

        Nested dataclasses give ``<field>_<subfield>`` names; tuples of ``length`` N give
        ``<field>_1 .. <field>_N``; booleans pack as 0 / 1 and strings with ``choices`` as the
        index of the choice.
        """
        names, converters = [], []
        for name, convert in _flatten(datacls, ()):
            names.append(prefix + name)
            converters.append(convert)
        out = cls(names)
        out._converters = tuple(converters)
        return out

    def pack(self, *instances):
        """Vector (float64) of dataclass instances, in this layout (from :meth:`of` and ``+``).

        Pass one instance per dataclass the layout was built from, in the same order.
        """
        if self._converters is None:
            raise TypeError("pack needs a layout built with Layout.of")
        values = []
        for obj in instances:
            _leaf_values(obj, _plan(type(obj)), values)
        if len(values) != self.size:
            raise ValueError(f"expected values for {self.size} slots, got {len(values)}")
        return np.array([convert(v) for convert, v in zip(self._converters, values)],
                        dtype=np.float64)


@functools.cache
def _plan(tp):
    """How to read the leaves of a dataclass type, in the order :meth:`Layout.of` flattens
    them: per field its name, the plan of its nested dataclass type (or None) and whether it
    is a tuple. Made once a type: a batch packs the same few types for every run."""
    hints = typing.get_type_hints(tp)
    return tuple((f.name, _plan(hints[f.name]) if dataclasses.is_dataclass(hints[f.name])
                  else None, typing.get_origin(hints[f.name]) is tuple)
                 for f in dataclasses.fields(tp))


def _leaf_values(obj, plan, out):
    """Append the leaf values of ``obj`` (nested dataclasses and tuples flattened, as its
    type's ``plan`` says) to ``out``."""
    for name, nested, is_tuple in plan:
        value = getattr(obj, name)
        if nested is not None:
            _leaf_values(value, nested, out)
        elif is_tuple:
            out.extend(value)
        else:
            out.append(value)


def _converter(tp, meta):
    if tp is bool:
        return float
    if tp is str:
        choices = meta.get("choices")
        if not choices:
            raise TypeError("a string parameter needs choices to be packed")
        return lambda v, c=tuple(choices): float(c.index(v))
    return float


def _flatten(datacls, path):
    hints = typing.get_type_hints(datacls)
    for f in dataclasses.fields(datacls):
        tp = hints[f.name]
        name = "_".join(str(p) for p in path + (f.name,))
        if dataclasses.is_dataclass(tp):
            yield from _flatten(tp, path + (f.name,))
        elif typing.get_origin(tp) is tuple:
            elem = typing.get_args(tp)[0]
            length = f.metadata.get("length")
            if length is None:
                raise TypeError(f"{datacls.__name__}.{f.name}: a packed tuple needs a length")
            for i in range(length):
                yield f"{name}_{i + 1}", _converter(elem, f.metadata)
        else:
            yield name, _converter(tp, f.metadata)
