"""Scratch arrays on the stack for compiled code: no heap allocation in the hot loop.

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
