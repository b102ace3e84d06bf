"""libm's exp and log for compiled kernels, called as ordinary external functions.

numba lowers ``math.exp`` and ``math.log`` to LLVM intrinsics, which LLVM may vectorize and
speculate: a loop that takes exp only of the entries above a threshold then evaluates it for every
entry, and each underflowing call goes through libm's slow error path (the HSMM E-step spent about
30 % of its time there). An external call may set errno, so LLVM leaves it where the code puts it.
Same libm functions, so the same values.
"""

from __future__ import annotations

from llvmlite import ir
from numba.core import cgutils, types
from numba.extending import intrinsic


def _external(name: str):
    @intrinsic
    def call(typingctx, x):
        def codegen(context, builder, signature, args):
            double = ir.DoubleType()
            function = cgutils.get_or_insert_function(builder.module, ir.FunctionType(double, [double]), name)
            return builder.call(function, args)
        return types.float64(types.float64), codegen
    return call


exp = _external("exp")
log = _external("log")
