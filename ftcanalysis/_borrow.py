"""Views of an array's rows that are not reference counted, for the kernels' lane loops.

In compiled code ``a[i]`` of a 2-D array is a view that holds a reference to ``a``'s memory: an
atomic increment when it is made and a decrement when it dies. numba's pruning pass removes the
pair when the view lives in straight-line code; the kernels' loop over the lanes of a block
(:mod:`ftcanalysis.kernel`) makes about twenty views a lane and step inside branches, where it
does not, and the counters sit on arrays both threads of a batch share. :func:`row` is ``a[i]``
with no owner (a null ``meminfo``, which numba's reference counting skips): the view is valid
only while ``a`` is, which in a kernel is the whole call (``a`` is an argument or allocated
before the loop). ``tests/test_kernel_ir.py`` checks that no reference counting is left in
the loop.
"""

from numba import types
from numba.core import cgutils
from numba.extending import intrinsic
from numba.np.arrayobj import make_array, populate_array

__all__ = ["row"]


@intrinsic
def row(typingctx, a, i):
    """``a[i]`` of a C-contiguous array of two or more dimensions, not reference counted."""
    if not (isinstance(a, types.Array) and a.ndim >= 2 and a.layout == "C"
            and isinstance(i, types.Integer)):
        return None
    view = a.copy(ndim=a.ndim - 1, layout="C")

    def codegen(context, builder, signature, args):
        src = make_array(a)(context, builder, args[0])
        out = make_array(view)(context, builder)
        shape = cgutils.unpack_tuple(builder, src.shape, a.ndim)
        strides = cgutils.unpack_tuple(builder, src.strides, a.ndim)
        index = context.cast(builder, args[1], signature.args[1], types.intp)
        data = builder.gep(src.data, [builder.mul(index, builder.sdiv(
            strides[0], context.get_constant(types.intp, context.get_abi_sizeof(
                context.get_data_type(a.dtype)))))])
        populate_array(out, data=data, shape=shape[1:], strides=strides[1:],
                       itemsize=src.itemsize, meminfo=None)
        return out._getvalue()

    return view(a, i), codegen
