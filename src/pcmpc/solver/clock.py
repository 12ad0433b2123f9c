"""A monotonic clock callable from compiled kernels, so a solve can stop at its deadline
inside the inner loop instead of between iterations of the Python outer loop.

``monotonic_ns()`` calls ``clock_gettime(CLOCK_MONOTONIC)`` by symbol name (resolved by
the JIT from the C library), which keeps the calling kernels cacheable on disk. It is the
clock of Python's ``time.monotonic_ns()``, so deadlines computed in Python compare with it.
On platforms without ``clock_gettime`` (Windows) ``HAVE_KERNEL_CLOCK`` is False and the
kernels receive a deadline they never reach: the deadline is then enforced between
inner solves only.
"""

from __future__ import annotations

import sys

import numba as nb
from llvmlite import ir
from numba import types
from numba.core import cgutils
from numba.extending import intrinsic

__all__ = ["monotonic_ns", "HAVE_KERNEL_CLOCK", "NEVER_NS"]

_CLOCK_MONOTONIC = {"linux": 1, "darwin": 6}.get(sys.platform)
HAVE_KERNEL_CLOCK = _CLOCK_MONOTONIC is not None
#: a deadline that is never reached (int64 max)
NEVER_NS = 2**63 - 1


@intrinsic
def _clock_gettime_ns(typingctx):
    def codegen(context, builder, signature, args):
        i32, i64 = ir.IntType(32), ir.IntType(64)
        timespec = ir.LiteralStructType([i64, i64])  # struct timespec {time_t; long} on LP64
        fnty = ir.FunctionType(i32, [i32, timespec.as_pointer()])
        fn = cgutils.get_or_insert_function(builder.module, fnty, "clock_gettime")
        ts = cgutils.alloca_once(builder, timespec)
        builder.call(fn, [ir.Constant(i32, _CLOCK_MONOTONIC or 1), ts])
        sec = builder.load(cgutils.gep_inbounds(builder, ts, 0, 0))
        nsec = builder.load(cgutils.gep_inbounds(builder, ts, 0, 1))
        return builder.add(builder.mul(sec, ir.Constant(i64, 1_000_000_000)), nsec)

    return types.int64(), codegen


if HAVE_KERNEL_CLOCK:

    @nb.njit(cache=True, nogil=True)
    def monotonic_ns():  # pragma: no cover - compiled
        """Nanoseconds of CLOCK_MONOTONIC (same clock as time.monotonic_ns())."""
        return _clock_gettime_ns()

else:  # pragma: no cover - platform dependent

    @nb.njit(cache=True, nogil=True)
    def monotonic_ns():
        return 0
