"""Where Numba's lowering of the robust step's body goes, by kind of IR instruction (issue #29).

Compiles a fresh copy of the static robust body (``controllers.robust.static_robust_body``, what the
static laws fly) with its helpers already compiled, timing every ``Lower.lower_inst`` call and
grouping them by kind: binary operations, 1-D and 2-D array reads and writes, calls, and the
rest.  Prints, largest first, the seconds, the count and the mean per instruction, and what the
lowering is of the whole compile (CPU time).  The grouping wraps Numba's lowering method for
this one compile; nothing of the library is changed.

Usage: ``python bench/bench_lowering.py [--top N]``
"""

from __future__ import annotations

import argparse
import collections
import os
import sys
import time

from numba import types
from numba.core import ir, lowering

import blfquad.controllers.robust as R
from blfquad.sim.engine import CTRL_SIG

sys.path.insert(0, os.path.dirname(__file__))
from bench_compile import fresh_copy  # noqa: E402


def _kind(lower, inst) -> str:
    if isinstance(inst, (ir.SetItem, ir.StaticSetItem)):
        return f"setitem {getattr(lower.typeof(inst.target.name), 'ndim', '?')}-D"
    if not isinstance(inst, ir.Assign):
        return type(inst).__name__
    v = inst.value
    if not isinstance(v, ir.Expr):
        return "assign " + type(v).__name__
    if v.op in ("getitem", "static_getitem"):
        t = lower.typeof(v.value.name)
        return f"getitem {t.ndim}-D" if isinstance(t, types.Array) else \
            f"getitem {type(t).__name__}"
    if v.op == "call":
        return "call " + type(lower.typeof(v.func.name)).__name__
    return v.op


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--top", type=int, default=12)
    args = ap.parse_args(argv)
    for fn, sig in R.STATIC_STEP_HELPERS:
        fn.compile(sig)
    seconds: collections.Counter = collections.Counter()
    count: collections.Counter = collections.Counter()
    original = lowering.Lower.lower_inst

    def timed(self, inst):
        t0 = time.perf_counter()
        try:
            return original(self, inst)
        finally:
            k = _kind(self, inst)
            seconds[k] += time.perf_counter() - t0
            count[k] += 1

    copy = fresh_copy(R.static_robust_body)
    lowering.Lower.lower_inst = timed
    try:
        t0 = time.process_time()
        copy.compile(CTRL_SIG.args)
        total = time.process_time() - t0
    finally:
        lowering.Lower.lower_inst = original
    low = sum(seconds.values())
    print(f"static robust body: compile {total:.2f} s CPU, of it lowering the "
          f"{sum(count.values())} IR instructions {low:.2f} s ({100 * low / total:.0f} %)")
    print(f"{'kind':24s} {'s':>7s} {'count':>6s} {'ms each':>8s} {'share':>6s}")
    for k, s in seconds.most_common(args.top):
        print(f"{k:24s} {s:7.3f} {count[k]:6d} {1000 * s / count[k]:8.2f} {100 * s / low:5.0f}%")


if __name__ == "__main__":
    main()
