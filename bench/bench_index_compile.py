"""Numba's compile time of 2-D against flat 1-D array accesses (issue #29, cold start).

Compiles two functions that differ only in how they index: 60 lines ``out[i, j] = A[i, j] *
2.0 + A[k, l]`` on (3, 3) arrays, and the same 60 lines on (9,) arrays (``out[3 i + j]``), each
a fresh dispatcher per round, interleaved, and prints the CPU time of each compile and their
ratio per round.  The robust step's body writes its 3 x 3 matrices as 2-D arrays
(``docs/compile_time.md``): this says what that costs its compile, not what it costs to run.

Usage: ``python bench/bench_index_compile.py [--rounds N]``
"""

from __future__ import annotations

import argparse
import statistics
import time

from numba import njit

LINES = 60


def _source(flat: bool) -> str:
    rows = []
    for n in range(LINES):
        i, j, k, m = n % 3, (n // 3) % 3, (n + 1) % 3, (n + 2) % 3
        if flat:
            rows.append(f"    out[{3 * i + j}] = A[{3 * i + j}] * 2.0 + A[{3 * k + m}]\n")
        else:
            rows.append(f"    out[{i}, {j}] = A[{i}, {j}] * 2.0 + A[{k}, {m}]\n")
    return "def f(A, out):\n" + "".join(rows)


def compile_seconds(flat: bool) -> float:
    ns: dict = {}
    exec(_source(flat), ns)  # a fresh function object: nothing compiled or cached yet
    sig = "(f8[::1], f8[::1])" if flat else "(f8[:, ::1], f8[:, ::1])"
    t0 = time.process_time()
    njit(ns["f"]).compile(sig)
    return time.process_time() - t0


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--rounds", type=int, default=5)
    args = ap.parse_args(argv)
    njit(lambda x: x).compile("(f8,)")  # Numba's one-off initialisation, outside the rounds
    ratios = []
    for r in range(args.rounds):
        two, one = compile_seconds(False), compile_seconds(True)
        ratios.append(two / one)
        print(f"round {r}: 2-D {two:.3f} s, flat {one:.3f} s, ratio {two / one:.2f}")
    print(f"{3 * LINES} accesses: 2-D against flat, min {min(ratios):.2f} median "
          f"{statistics.median(ratios):.2f} (CPU time of the compile)")


if __name__ == "__main__":
    main()
