"""Scratch arrays on the stack, and views without owners, for compiled code: no heap
allocation or reference count in the hot loop.

``carray(stack_f64(9), (3, 3))`` inside an ``njit`` function is a (3, 3) float64 array whose
storage is reserved in that function's own stack frame (one ``alloca`` in its entry block, per
call site), like ``np.empty((3, 3))`` but without the allocator, the reference count and the
free: a few nanoseconds instead of about 20 ns per array.  The contents start undefined (as
``np.empty``'s).

Rules: the size must be a literal integer; call ``stack_f64`` in the function that uses the
array (never in a helper that returns it: its frame is gone when it returns); the array must not
outlive the call (never return it or store it); a call site inside a loop gives the same memory
at every iteration.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from llvmlite import ir
from numba import types
from numba.core import cgutils
from numba.extending import intrinsic

if TYPE_CHECKING:
    # the signature compiled code calls: Numba's stub types an intrinsic's call as its typing
    # function's, (typingctx, n) -> Never, which leaves every body after it unreachable to mypy
    def stack_f64(n: int) -> Any:
        """Pointer to ``n`` (a literal int) float64 slots in the caller's stack frame."""

else:

    @intrinsic(prefer_literal=True)
    def stack_f64(typingctx, n):
        """Pointer to ``n`` (a literal int) float64 slots in the caller's stack frame."""
        if not isinstance(n, types.IntegerLiteral):
            return None
        size = n.literal_value

        def codegen(context, builder, sig, args):
            return cgutils.alloca_once(builder, ir.DoubleType(), size=size)

        return types.CPointer(types.float64)(n), codegen


if TYPE_CHECKING:

    def borrowed(a: Any) -> Any:
        """``a`` as a view that compiled code does not reference-count (see below)."""

else:

    @intrinsic
    def borrowed(typingctx, a):
        """``a`` (an array) as the same view without its owner: the result's ``meminfo`` and
        ``parent`` are null, so Numba's reference counting of it is a null test instead of an
        atomic add on the owner's count.

        Why: Numba increfs every array argument on entry to a compiled function and decrefs it
        on exit; its pruning pass removes those pairs only when the function's control flow is
        simple, and a controller step's is not (loops, branches): ``robust_step`` paid about 20
        atomic adds (an uncontended ``lock add`` and a call, several ns each) per call, 30 % of
        its time by ``perf``.  A step that takes its arrays through ``borrowed`` into a body
        function pays none there.

        Rules: the result must not outlive the call that received ``a`` (the caller's reference
        keeps the memory alive only that long): never store it, return it or put it in a
        container; take it at the top of a step, for that step's body.
        """
        if not isinstance(a, types.Array):
            return None

        def codegen(context, builder, sig, args):
            src = context.make_array(sig.args[0])(context, builder, value=args[0])
            out = context.make_array(sig.return_type)(context, builder)
            for name in ("nitems", "itemsize", "data", "shape", "strides"):
                setattr(out, name, getattr(src, name))
            out.meminfo = cgutils.get_null_value(out.meminfo.type)
            out.parent = cgutils.get_null_value(out.parent.type)
            return out._getvalue()

        return a(a), codegen


if TYPE_CHECKING:

    def lane(a: Any, b: int, nb: int, n: int) -> Any:
        """Lane ``b`` of a structure-of-arrays block ``a`` as an ``n``-float strided view."""

else:

    @intrinsic
    def lane(typingctx, a, b, nb, n):
        """Lane ``b`` of a flat structure-of-arrays block ``a`` (component ``i`` of lane ``b``
        at ``i * nb + b``): the ``n``-float strided view ``a[b::nb]`` without an owner
        (:func:`borrowed`'s rule: it must not outlive the call) and without the slice's bounds
        arithmetic.

        Why not ``a[b::nb]``: LLVM does not vectorise a loop over lanes that makes slices, for
        Numba's reference count of each view ("call instruction cannot be vectorized"), nor
        ``borrowed(a)[b::nb]`` (``bench/bench_soa.py`` prints its remarks); this view it does.
        """
        if not (isinstance(a, types.Array) and a.ndim == 1):
            return None
        view = types.Array(a.dtype, 1, "A")

        def codegen(context, builder, sig, args):
            src = context.make_array(sig.args[0])(context, builder, value=args[0])
            out = context.make_array(view)(context, builder)
            _, at, step, rows = args
            itemsize = context.get_constant(types.intp, context.get_abi_sizeof(
                context.get_data_type(a.dtype)))
            out.data = builder.gep(src.data, [at])
            out.shape = cgutils.pack_array(builder, [rows])
            out.strides = cgutils.pack_array(builder, [builder.mul(step, itemsize)])
            out.nitems = rows
            out.itemsize = itemsize
            out.meminfo = cgutils.get_null_value(out.meminfo.type)
            out.parent = cgutils.get_null_value(out.parent.type)
            return out._getvalue()

        return view(a, types.intp, types.intp, types.intp), codegen
