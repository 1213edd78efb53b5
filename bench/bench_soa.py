"""Structure-of-arrays across vehicles: what SIMD over a batch buys, measured (issue #29).

The batch kernel (``sim.engine.run_batch``) flies each run as the scalar ``run_loop`` (``prange``
over runs): one vehicle at a time, its state an array of structures (AoS).  This bench decides
whether laying the batch out as structure-of-arrays (SoA: a block of ``nb`` vehicles is one flat
array, component ``i`` of vehicle ``b`` at ``i * nb + b``, the loops over ``b`` innermost,
branch-free) lets LLVM vectorise the plant's RK4 across vehicles, and what that would buy against
crazyflow.  Printed from one run (CPU time per vehicle-step, min / median over interleaved
rounds, ratios to the reference in the same process):

1. the bench's bare plant (``bare_loop._bare_deriv``'s equations written over a block) with
   ``bare_rk4``'s RK4 in its order, blocks of 1 (the SoA code on one vehicle) to 1024 vehicles,
   fastmath off and on, Numba's ``python`` and ``numpy`` error models, two loop orders (each
   block flies all its steps before the next; every step visits every block), against the same
   plant AoS one vehicle at a time: ``bare_loop.bare_rk4`` itself and its code recompiled with
   other options; for each kernel LLVM's loop-vectoriser remarks (how many loops it vectorised,
   at what width, and why it refused the others), the packed zmm / ymm / xmm against scalar
   floating-point instructions in its assembly (static counts: LLVM keeps a scalar copy of each
   vectorised loop), and the largest difference of its final states from the reference's;
2. blfquad's own plant (``models.quadrotor.quadrotor_deriv_body``: the same Python function
   compiled inline into the loop over a block's vehicles, on strided views of the block; no
   equation copied) under the same RK4, against ``plant_seconds_per_step``'s code, and the
   experiment that isolates what stops the vectoriser (the body with its turbulence-table lookup
   stubbed: bit-identical on these flights, which have no turbulence; not a plant);
3. the batch kernel at crazyflow's set-up (``bench_batch.py``'s runs), what its step costs
   beside the plant's RK4, what the measured SoA plant projects for it, crazyflow itself (twice:
   its per-CPU-second figure moves with the load) if it is importable, and the verdict on the
   >= 5x target with its reason.

This is the experiment that led to the production block kernel (``sim.engine.run_blocks``,
``bench_batch.py`` times it); about 5 minutes, most of it compiling part 2's kernels.

Usage: ``python bench/bench_soa.py [--vehicles 1000] [--steps 1000] [--repeats 5]
[--duration 10] [--no-batch] [--no-crazyflow]``; crazyflow is timed only in an interpreter that
has it (``pip install crazyflow==0.4.0``, JAX).
"""

from __future__ import annotations

import argparse
import contextlib
import os
import re
import sys
import tempfile
import time
from types import FunctionType

# crazyflow needs scipy's array API, which must be chosen before scipy is first imported
os.environ.setdefault("SCIPY_ARRAY_API", "1")

import llvmlite.binding as llvm  # noqa: E402
import numpy as np  # noqa: E402
from numba import njit  # noqa: E402

sys.path.insert(0, os.path.dirname(__file__))
import bare_loop  # noqa: E402
from bare_loop import (  # noqa: E402
    _bare_deriv,
    _plant_rk4,
    bare_rk4,
    plant_seconds_per_step,
)

from blfquad.models import quadrotor  # noqa: E402
from blfquad.models.quadrotor import QuadrotorPlant, quadrotor_deriv_body  # noqa: E402
from blfquad.sim import engine  # noqa: E402
from blfquad.sim.scratch import borrowed, lane  # noqa: E402

NX = 17  # the bare plant's and blfquad's quadrotor state (layout.QX_N)
DT = 1e-3


# ---------------------------------------------------------------------------------------------
# the SoA kernels.  A block of ``nb`` vehicles is one flat array: component ``i`` of vehicle
# ``b`` at ``i * nb + b``.  ``nb`` is a constant of each compiled kernel (a closure value), so
# every row's offset is a constant: LLVM sees the rows of one array as one object at known
# distances, one alias check per pair of arrays instead of one per row (the design's reason;
# not measured against a run-time ``nb``).
# ---------------------------------------------------------------------------------------------
def _bare_block_deriv(nb, opts):
    """The bare plant's derivative (``bare_loop._bare_deriv``'s equations) over one block.

    A copy by design, as the bare plant itself is the benches' own second implementation of a
    quadrotor; :func:`measure` checks its states against ``bare_rk4``'s."""

    @njit(inline="always", **opts)
    def deriv(t, x, w, p, out):
        for b in range(nb):
            qw, qx, qy, qz = x[6 * nb + b], x[7 * nb + b], x[8 * nb + b], x[9 * nb + b]
            wx, wy, wz = x[10 * nb + b], x[11 * nb + b], x[12 * nb + b]
            f = 0.0
            tx = ty = tz = 0.0
            for i in range(4):
                r = x[(13 + i) * nb + b]
                fi = p[0] * r * r
                f += fi
                tx += p[2 + i] * fi
                ty += p[6 + i] * fi
                tz += p[10 + i] * fi
            r02 = 2.0 * (qx * qz + qw * qy)
            r12 = 2.0 * (qy * qz - qw * qx)
            r22 = 1.0 - 2.0 * (qx * qx + qy * qy)
            m = p[1]
            out[0 * nb + b] = x[3 * nb + b]
            out[1 * nb + b] = x[4 * nb + b]
            out[2 * nb + b] = x[5 * nb + b]
            out[3 * nb + b] = f * r02 / m
            out[4 * nb + b] = f * r12 / m
            out[5 * nb + b] = f * r22 / m - 9.81
            out[6 * nb + b] = -0.5 * (qx * wx + qy * wy + qz * wz)
            out[7 * nb + b] = 0.5 * (qw * wx + qy * wz - qz * wy)
            out[8 * nb + b] = 0.5 * (qw * wy + qz * wx - qx * wz)
            out[9 * nb + b] = 0.5 * (qw * wz + qx * wy - qy * wx)
            out[10 * nb + b] = (tx - (p[15] - p[16]) * wy * wz) / p[14]
            out[11 * nb + b] = (ty - (p[16] - p[14]) * wz * wx) / p[15]
            out[12 * nb + b] = (tz - (p[14] - p[15]) * wx * wy) / p[16]
            for i in range(4):
                out[(13 + i) * nb + b] = (w[i * nb + b] - x[(13 + i) * nb + b]) / 0.0125

    return deriv


@njit(inline="always")
def _no_turbulence(t, pp):
    """Stand-in for ``models.turbulence.turbulence_at`` in the isolating experiment only."""
    return 0.0, 0.0, 0.0


def _plant_block_deriv(nb, opts, stub_turbulence=False, view="lane"):
    """blfquad's own derivative over one block: ``quadrotor_deriv_body`` itself (the same
    Python function, compiled inline here) called per vehicle on the block's strided views
    (stride ``nb``, a constant), so no equation is copied.

    ``stub_turbulence`` compiles the same body with its turbulence-table lookup
    (``turbulence_at``, behind ``if pp[QP_TURB_START] != 0``) replaced by zeros: the experiment
    that isolates what stops the vectoriser.  Bit-identical on these flights (they have no
    turbulence table), wrong on a turbulent one: not a plant.  ``view`` is how each vehicle's
    view is made: ``"lane"`` (``sim.scratch.lane``), or for :func:`view_experiment` ``"slice"``
    (``x[b::nb]``) and ``"borrowed slice"`` (``borrowed(x)[b::nb]``)."""
    fn = quadrotor_deriv_body.py_func
    if stub_turbulence:
        fn = FunctionType(fn.__code__, dict(vars(quadrotor), turbulence_at=_no_turbulence),
                          "body_without_turbulence")
    body = njit(inline="always", **opts)(fn)

    if view == "lane":
        @njit(inline="always", **opts)
        def deriv(t, x, w, p, out):
            pb = borrowed(p)
            for b in range(nb):
                body(t, lane(x, b, nb, NX), lane(w, b, nb, 4), pb, lane(out, b, nb, NX))
    elif view == "slice":
        @njit(inline="always", **opts)
        def deriv(t, x, w, p, out):
            for b in range(nb):
                body(t, x[b::nb], w[b::nb], p, out[b::nb])
    else:
        @njit(inline="always", **opts)
        def deriv(t, x, w, p, out):
            xb, wb, pb, ob = borrowed(x), borrowed(w), borrowed(p), borrowed(out)
            for b in range(nb):
                body(t, xb[b::nb], wb[b::nb], pb, ob[b::nb])

    return deriv


def view_experiment(pp: np.ndarray, nb: int = 16) -> None:
    """LLVM's remarks on one derivative over a block (the stubbed body, so that the
    turbulence lookup is not what stops it) for each way of making the vehicles' views."""
    opts = dict(fastmath=False, error_model="numpy", boundscheck=False)
    x, w, out = np.zeros(NX * nb), np.zeros(4 * nb), np.zeros(NX * nb)
    print(f"  how each vehicle's view is made (one derivative over a block of {nb}, turbulence "
          f"lookup stubbed; LLVM's remarks):")
    for view in ("slice", "borrowed slice", "lane"):
        deriv = _plant_block_deriv(nb, opts, True, view)

        @njit(**opts)
        def one(x, w, p, out, deriv=deriv):
            deriv(0.0, x, w, p, out)

        rs: list[str] = []
        with llvm_remarks(rs):
            one(x, w, pp, out)
        print(f"    {view:<15s} {remarks_text(rs)}")


def _soa_kernels(deriv, nb, normalise, opts):
    """Two loop orders of the RK4 (``bare_rk4``'s operations, in its order) over blocks.

    ``blocks_outer(X, W, p, n, dt)`` flies each block its ``n`` steps before the next (the block
    stays in L1); ``steps_outer`` visits every block at every step.  ``X`` is (blocks, NX * nb),
    ``W`` (blocks, 4 * nb); ``normalise`` renormalises the quaternion as ``bare_rk4`` does."""

    @njit(inline="always", **opts)
    def step(t, x, w, p, dt, k1, k2, k3, k4, xt):
        deriv(t, x, w, p, k1)
        for j in range(NX * nb):
            xt[j] = x[j] + 0.5 * dt * k1[j]
        deriv(t + 0.5 * dt, xt, w, p, k2)
        for j in range(NX * nb):
            xt[j] = x[j] + 0.5 * dt * k2[j]
        deriv(t + 0.5 * dt, xt, w, p, k3)
        for j in range(NX * nb):
            xt[j] = x[j] + dt * k3[j]
        deriv(t + dt, xt, w, p, k4)
        for j in range(NX * nb):
            x[j] += dt / 6.0 * (k1[j] + 2.0 * k2[j] + 2.0 * k3[j] + k4[j])
        if normalise:
            for b in range(nb):
                nq = 1.0 / np.sqrt(x[6 * nb + b] ** 2 + x[7 * nb + b] ** 2 + x[8 * nb + b] ** 2
                                   + x[9 * nb + b] ** 2)
                for i in range(6, 10):
                    x[i * nb + b] *= nq

    @njit(**opts)
    def blocks_outer(X, W, p, n, dt):
        k1, k2, k3, k4, xt = (np.empty(NX * nb), np.empty(NX * nb), np.empty(NX * nb),
                              np.empty(NX * nb), np.empty(NX * nb))
        for c in range(X.shape[0]):
            x, w = X[c], W[c]
            for s in range(n):
                step(s * dt, x, w, p, dt, k1, k2, k3, k4, xt)
        return X[0, 2 * nb]

    @njit(**opts)
    def steps_outer(X, W, p, n, dt):
        k1, k2, k3, k4, xt = (np.empty(NX * nb), np.empty(NX * nb), np.empty(NX * nb),
                              np.empty(NX * nb), np.empty(NX * nb))
        for s in range(n):
            for c in range(X.shape[0]):
                step(s * dt, X[c], W[c], p, dt, k1, k2, k3, k4, xt)
        return X[0, 2 * nb]

    return blocks_outer, steps_outer


# ---------------------------------------------------------------------------------------------
# the AoS references: bare_rk4 and _plant_rk4 themselves, one vehicle after another, and their
# code recompiled with other options (the modules' globals swapped: no copy of either)
# ---------------------------------------------------------------------------------------------
@njit(cache=True)
def _aos_bare(X, w, p, n, dt):
    for b in range(X.shape[0]):
        bare_rk4(X[b], w, p, n, dt)
    return X[0, 2]


def _aos_bare_variant(inline: bool, fastmath: bool, error_model: str):
    """``bare_rk4``'s own code over the vehicles one after another, recompiled with other
    options: its derivative inlined (Numba IR) or called, fastmath, the error model (the module's
    globals swapped for the compiled derivative: no copy of either function)."""
    opts = dict(fastmath=fastmath, error_model=error_model, boundscheck=False)
    d = njit(inline="always" if inline else "never", **opts)(_bare_deriv.py_func)
    g = dict(vars(bare_loop), _bare_deriv=d)
    rk4 = njit(**opts)(FunctionType(bare_rk4.py_func.__code__, g, "bare_rk4_variant"))

    @njit(**opts)
    def run(X, w, p, n, dt):
        for b in range(X.shape[0]):
            rk4(X[b], w, p, n, dt)
        return X[0, 2]

    return run, rk4


@njit(cache=True)
def _aos_plant(X, w, pp, n, dt):
    for b in range(X.shape[0]):
        _plant_rk4(X[b], w, pp, n, dt)
    return X[0, 2]


def _aos_plant_numpy():
    """``_plant_rk4``'s code with every function on its path (``rk4_step``, ``quadrotor_deriv``,
    ``quadrotor_deriv_body``) recompiled with ``error_model="numpy"`` and nothing else
    changed (the modules' globals swapped: no copy)."""
    opts = dict(error_model="numpy")
    body = njit(**opts)(quadrotor_deriv_body.py_func)
    deriv = njit(**opts)(FunctionType(quadrotor.quadrotor_deriv.py_func.__code__,
                                      dict(vars(quadrotor), quadrotor_deriv_body=body), "qd"))
    rk4 = njit(**opts)(engine.rk4_step.py_func)
    loop = njit(**opts)(FunctionType(_plant_rk4.py_func.__code__,
                                     dict(vars(bare_loop), rk4_step=rk4, quadrotor_deriv=deriv),
                                     "plant_rk4_numpy"))

    @njit(**opts)
    def run(X, w, pp, n, dt):
        for b in range(X.shape[0]):
            loop(X[b], w, pp, n, dt)
        return X[0, 2]

    return run


# ---------------------------------------------------------------------------------------------
# helpers
# ---------------------------------------------------------------------------------------------
def to_blocks(A: np.ndarray, nb: int) -> np.ndarray:
    """(B, m) rows -> (ceil(B / nb), m * nb) SoA blocks; the last block is padded with copies of
    the last row (they are flown and paid for, not counted)."""
    B, m = A.shape
    nblk = -(-B // nb)
    P = np.concatenate([A, np.repeat(A[-1:], nblk * nb - B, axis=0)])
    return np.ascontiguousarray(P.reshape(nblk, nb, m).transpose(0, 2, 1)).reshape(nblk, m * nb)


def from_blocks(X: np.ndarray, nb: int, B: int) -> np.ndarray:
    """Inverse of :func:`to_blocks` (the padding dropped)."""
    nblk = X.shape[0]
    return X.reshape(nblk, -1, nb).transpose(0, 2, 1).reshape(nblk * nb, -1)[:B]


_PACKED = re.compile(r"^\s*v\w+p[ds]\s.*\b(zmm|ymm|xmm)\d+")
_SCALAR = re.compile(r"^\s*v\w+s[d]\s.*\bxmm\d+")


def vector_census(fn) -> dict[str, int]:
    """Packed floating-point instructions by register width, and scalar ones, in ``fn``'s
    assembly (its first compiled signature)."""
    asm = fn.inspect_asm(fn.signatures[0])
    counts = dict(zmm=0, ymm=0, xmm=0, scalar=0)
    for line in asm.splitlines():
        m = _PACKED.match(line)
        if m:
            counts[m.group(1)] += 1
        elif _SCALAR.match(line):
            counts["scalar"] += 1
    return counts


def census_text(c: dict[str, int]) -> str:
    return (f"asm: packed zmm {c['zmm']}, ymm {c['ymm']}, xmm {c['xmm']}; scalar {c['scalar']}")


@contextlib.contextmanager
def llvm_remarks(into: list[str]):
    """Collect LLVM's loop-vectoriser remarks (written to fd 2 while compiling) into ``into``."""
    sys.stderr.flush()
    saved = os.dup(2)
    with tempfile.TemporaryFile(mode="w+") as f:
        os.dup2(f.fileno(), 2)
        try:
            yield
        finally:
            os.dup2(saved, 2)
            os.close(saved)
            f.seek(0)
            into.extend(line.split("loop-vectorize")[-1].split(":0:0: ")[-1].strip()
                        for line in f if "remark" in line)


_NOISE = "vectorization and interleaving are explicitly disabled"  # LLVM's scalar remainders


def remarks_text(rs: list[str]) -> str:
    """LLVM's verdict on the loops of one compiled kernel, from its remarks: the loops it
    vectorised (and at what width), those it refused, and its reasons."""
    if not rs:
        return "LLVM: no remarks (loaded from the cache)"
    done = [r for r in rs if r.startswith("vectorized loop")]
    refused = sum(r.startswith("loop not vectorized") and ":" not in r for r in rs)
    widths = sorted({r.split("width: ")[1].split(",")[0] for r in done})
    why = sorted({r.split("loop not vectorized: ")[1] for r in rs
                  if r.startswith("loop not vectorized: ") and _NOISE not in r})
    return (f"LLVM: {len(done)} loops vectorised (width {'/'.join(widths) or '-'}), "
            f"{refused} refused" + (f" ({'; '.join(why)})" if why else ""))


# ---------------------------------------------------------------------------------------------
def bare_states(B: int, rng) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``bare_loop``'s own start (hover at 1 m, rotors at 540 rad/s, ``p``) with small random
    offsets per vehicle so that no two lanes are equal."""
    X = np.zeros((B, NX))
    X[:, 2], X[:, 6] = 1.0, 1.0
    X[:, 13:17] = 540.0
    X[:, 0:3] += rng.uniform(-0.05, 0.05, (B, 3))
    X[:, 10:13] += rng.uniform(-0.1, 0.1, (B, 3))
    w = np.full(4, 540.0) + np.array([1.0, -1.0, 0.5, -0.5])
    p = np.r_[8.5e-6, 1.0, np.full(15, 0.01)]
    return X, w, p


def plant_states(B: int, rng) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    plant = QuadrotorPlant("pelican")
    x0 = plant.hover_state(np.array([0.0, 0.0, 1.0]))
    X = np.repeat(x0[None, :], B, axis=0)
    X[:, 0:3] += rng.uniform(-0.05, 0.05, (B, 3))
    X[:, 10:13] += rng.uniform(-0.1, 0.1, (B, 3))
    w = x0[13:17] + np.array([1.0, -1.0, 0.5, -0.5])
    return X, w, plant.params()


def soa_entry(make_deriv, normalise, nb, fastmath, em, order="blocks", stub=False) -> dict:
    """One SoA kernel, built (not yet compiled) with these options."""
    opts = dict(fastmath=fastmath, error_model=em, boundscheck=False)
    deriv = make_deriv(nb, opts, True) if stub else make_deriv(nb, opts)
    blocks, steps = _soa_kernels(deriv, nb, normalise, opts)
    label = (f"SoA nb={nb:<4d} fastmath={'on ' if fastmath else 'off'} error_model={em:<6s} "
             f"{order}-outer" + (", turbulence lookup stubbed" if stub else ""))
    return dict(label=label, fn=blocks if order == "blocks" else steps, nb=nb,
                fastmath=fastmath, em=em, order=order, stub=stub)


def measure(title, entries, X0, w, p, args) -> list[dict]:
    """Time ``entries`` (the first is the reference) interleaved over ``args.repeats`` rounds on
    the same ``B`` starts and ``args.steps`` steps; print min / median CPU time per vehicle-step,
    the ratio to the reference, the largest state difference from it and the vector census."""
    B, n = X0.shape
    n = args.steps
    W = np.repeat(w[None, :], B, axis=0)
    for e in entries:
        nb = e.get("nb")
        e["X0"] = X0 if nb is None else to_blocks(X0, nb)
        e["W"] = w if nb is None else to_blocks(W, nb)
        t = time.perf_counter()
        e["remarks"] = []
        with llvm_remarks(e["remarks"]):
            e["fn"](e["X0"].copy(), e["W"], p, 1, DT)  # compile (or load) and warm
        e["compile"] = time.perf_counter() - t
        e["ts"] = []
    for _ in range(args.repeats):
        for e in entries:
            x = e["X0"].copy()
            t = time.process_time()
            e["fn"](x, e["W"], p, n, DT)
            e["ts"].append(time.process_time() - t)
            e["X"] = x if e.get("nb") is None else from_blocks(x, e["nb"], B)
    ref = entries[0]
    print(f"\n{title}: B = {B}, {n} RK4 steps of {DT * 1e3:g} ms each, {args.repeats} rounds "
          f"interleaved; CPU time per vehicle-step, min / median; ratio = reference min / min")
    for e in entries:
        e["min"], e["med"] = min(e["ts"]) / (B * n), float(np.median(e["ts"])) / (B * n)
        e["diff"] = float(np.max(np.abs(e["X"] - ref["X"])))
        e["census"] = vector_census(e["fn"])
        same = "reference" if e is ref else (
            "bit-identical" if e["diff"] == 0.0 else f"max |diff| {e['diff']:.1e}")
        print(f"  {e['label']:<62s} {e['min'] * 1e9:6.1f} / {e['med'] * 1e9:6.1f} ns  "
              f"{ref['min'] / e['min']:5.2f}x  {same}")
        print(f"      {remarks_text(e['remarks'])}; {census_text(e['census'])}; first call "
              f"{e['compile']:.1f} s")
    return entries


def _nvec(e) -> int:
    return sum(r.startswith("vectorized loop") for r in e["remarks"])


def _pick(entries, **kw) -> dict:
    return next(e for e in entries if all(e.get(k) == v for k, v in kw.items()))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--vehicles", type=int, default=1000)
    ap.add_argument("--steps", type=int, default=1000, help="RK4 steps per timing")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--duration", type=float, default=10.0, help="s per batch flight (part 3)")
    ap.add_argument("--no-batch", action="store_true", help="skip the batch kernel's run")
    ap.add_argument("--no-crazyflow", action="store_true", help="skip crazyflow even if present")
    args = ap.parse_args()
    with open("/proc/loadavg") as f:
        print(f"load average {' '.join(f.read().split()[:3])} (2 shared cores: compare ratios)")
    rng = np.random.default_rng(0)
    B = args.vehicles

    llvm.set_option("", "-pass-remarks=loop-vectorize")
    llvm.set_option("", "-pass-remarks-missed=loop-vectorize")
    llvm.set_option("", "-pass-remarks-analysis=loop-vectorize")

    # 1. the bare plant -------------------------------------------------------------------
    X0, w, p = bare_states(B, rng)
    mk = _bare_block_deriv
    entries = [dict(label="AoS bare_rk4 itself (the benches' reference)", fn=_aos_bare)]
    for inline, fm in ((False, False), (True, False), (True, True)):
        entries.append(dict(label=(f"AoS bare_rk4's code, deriv "
                                   f"{'inlined' if inline else 'called '}, fastmath="
                                   f"{'on ' if fm else 'off'} error_model=numpy"),
                            fn=_aos_bare_variant(inline, fm, "numpy")[0]))
    entries.append(soa_entry(mk, True, 1, False, "numpy"))  # the SoA code on one vehicle
    entries += [soa_entry(mk, True, 64, fm, em, order) for fm in (False, True)
                for em in ("python", "numpy") for order in ("blocks", "steps")]
    entries += [soa_entry(mk, True, nb, False, "numpy") for nb in (8, 16, 32, 128, 256, 1024)]
    entries += [soa_entry(mk, True, nb, True, "numpy") for nb in (8, 1024)]
    r1 = measure("1. the bench's bare plant (bare_loop._bare_deriv's equations)", entries,
                 X0, w, p, args)
    aos1, one1 = r1[0], _pick(r1, nb=1)
    best1 = min((e for e in r1 if e.get("nb", 1) > 1 and not e["fastmath"]),
                key=lambda e: e["min"])
    fm1 = min((e for e in r1 if e.get("fastmath")), key=lambda e: e["min"])
    simd1 = one1["min"] / best1["min"]
    print(f"  -> best SoA without fastmath: {best1['label'].strip()}, {best1['min'] * 1e9:.1f} "
          f"ns, {aos1['min'] / best1['min']:.2f}x bare_rk4, "
          f"{'bit-identical' if best1['diff'] == 0 else 'NOT bit-identical'}.  Of that, "
          f"{aos1['min'] / one1['min']:.2f}x is not SIMD (the SoA code on one vehicle: "
          f"derivative inlined, error_model=numpy, i.e. no ZeroDivisionError test per "
          f"division) and {simd1:.2f}x is SIMD across vehicles (the same code, nb=1 -> "
          f"nb={best1['nb']}).  fastmath adds {best1['min'] / fm1['min']:.2f}x "
          f"({fm1['label'].strip()}; max |diff| {fm1['diff']:.1e}: it reassociates and "
          f"contracts, so a production kernel could not use it without saying so)")

    # 2. blfquad's own plant ----------------------------------------------------------------
    plant = None
    if simd1 < 1.7:
        print(f"\n2. skipped: SIMD across vehicles buys {simd1:.2f}x < 1.7x on the bare plant")
    else:
        X0, w, pp = plant_states(B, rng)
        mk = _plant_block_deriv
        entries = [dict(label="AoS _plant_rk4 (plant_seconds_per_step's code)", fn=_aos_plant),
                   dict(label="AoS _plant_rk4's code, every function error_model=numpy",
                        fn=_aos_plant_numpy())]
        entries += [soa_entry(mk, False, nb, False, "numpy") for nb in (1, 16, 64)]
        entries += [soa_entry(mk, False, nb, False, "numpy", stub=True) for nb in (1, 16, 64)]
        r2 = measure("2. blfquad's Pelican plant (models.quadrotor.quadrotor_deriv_body "
                     "inlined per vehicle on strided views of the block: no equation copied)",
                     entries, X0, w, pp, args)
        plant = dict(aos=r2[0]["min"])
        # one vehicle: the real and the stubbed body are the same scalar code on these flights
        # (the lookup's branch is never taken); the faster of the two is the baseline of both
        # (a VM's steal time can inflate one run's CPU time)
        one = min((e for e in r2 if e.get("nb") == 1), key=lambda e: e["min"])
        for stub in (False, True):
            best = min((e for e in r2 if e.get("nb", 1) > 1 and e["stub"] == stub),
                       key=lambda e: e["min"])
            plant["stub" if stub else "soa"] = best["min"]
            print(f"  -> {'turbulence lookup stubbed' if stub else 'the real body'}: best "
                  f"nb={best['nb']}, {best['min'] * 1e9:.1f} ns, "
                  f"{r2[0]['min'] / best['min']:.2f}x the AoS plant, "
                  f"{'bit-identical' if best['diff'] == 0 else 'NOT bit-identical'}; "
                  f"not SIMD (inlined, numpy error model, one vehicle) "
                  f"{r2[0]['min'] / one['min']:.2f}x, SIMD across vehicles "
                  f"{one['min'] / best['min']:.2f}x; {remarks_text(best['remarks'])}")
        view_experiment(pp)
        real = [e for e in r2 if e.get("nb", 1) > 1 and not e["stub"]]
        stubbed = [e for e in r2 if e.get("nb", 1) > 1 and e["stub"]]
        blocked = all(any("cannot identify array bounds" in r for r in e["remarks"])
                      for e in real)
        freed = all(not any("cannot identify array bounds" in r for r in e["remarks"])
                    for e in stubbed) and min(_nvec(e) for e in stubbed) > max(_nvec(e)
                                                                              for e in real)
        if blocked and freed:
            print("  So the real body's loop over the block's vehicles is not vectorised, and "
                  "its blocker is the turbulence-table lookup (turbulence_at: pp indexed by a "
                  "value computed from t, behind `if pp[QP_TURB_START] != 0`), whose address "
                  "LLVM cannot bound for its alias checks against the stores ('cannot identify "
                  "array bounds'): with that lookup stubbed, the only change, the lane loop "
                  "vectorises (more loops vectorised, that remark gone).  A production SoA plant "
                  "would take each vehicle's turbulence as an input evaluated outside the lane "
                  "loop (a change to the model's code, not made here).")
        else:
            print("  (LLVM's remarks above are not the pattern this bench was written from: "
                  "the real body's lane loop refused with 'cannot identify array bounds', the "
                  "stubbed body's vectorised; read them)")
    for kind in ("", "-missed", "-analysis"):  # quiet for the rest of the process
        llvm.set_option("", f"-pass-remarks{kind}=none-such-pass")
    report(args, plant)


def report(args, plant) -> None:
    """Part 3: the batch kernel, crazyflow, the projection and the verdict."""
    import importlib.util

    print(f"\n3. what it projects for the batch (B = {args.vehicles}, {args.duration:g} s, 1 kHz "
          f"physics, 100 Hz control, 100 Hz recording: bench_batch.py's crazyflow set-up)")
    plant_aos = plant["aos"] if plant else plant_seconds_per_step()
    batch = None
    if not args.no_batch:
        from bench_batch import _runs

        from blfquad.sim import simulate

        kernel: list[float] = []
        run_kernel = simulate._run_kernel

        def timed_kernel(*a):  # the compiled call alone, to split off the set-up around it
            c = time.process_time()
            run_kernel(*a)
            kernel.append(time.process_time() - c)

        simulate._run_kernel = timed_kernel
        try:
            simulate.simulate_batch(_runs(2, 0.01, 100))  # load the kernels
            runs = _runs(args.vehicles, args.duration, 100)
            steps = args.vehicles * int(round(args.duration * 1000))
            c = time.process_time()
            res = simulate.simulate_batch(runs)
            batch = (time.process_time() - c) / steps
        finally:
            simulate._run_kernel = run_kernel
        assert all(o.ok for o in res.outcomes), res.outcomes[0]
        del res
        fly = kernel[-1] / steps
        print(f"  batch (simulate_batch): {batch * 1e9:.1f} ns CPU per vehicle-step "
              f"({1 / batch:.3g} per CPU-second): set-up and results around the compiled call "
              f"{(batch - fly) * 1e9:.1f} ns, the compiled call {fly * 1e9:.1f} ns = the plant's "
              f"RK4 {plant_aos * 1e9:.1f} ns (part 2's reference) + the rest of the step "
              f"(controller, sensor, the engine's step with its function-pointer calls, checks, "
              f"recording) {(fly - plant_aos) * 1e9:.1f} ns")
    cf = None
    if args.no_crazyflow or importlib.util.find_spec("crazyflow") is None:
        print("  crazyflow not timed (not importable in this interpreter, or --no-crazyflow): "
              "run this bench with an interpreter that has crazyflow 0.4.0 "
              "(pip install crazyflow==0.4.0, JAX) to time it in the same process")
    else:
        from bench_batch import _crazyflow

        cfs = []
        for _ in range(2):  # its per-CPU-second figure moves with the machine's load: twice
            r = _crazyflow(args.vehicles, args.duration)
            cfs.append(r["cpu"])
            print(f"  crazyflow {r['version']} (JAX, CPU, same B and rates): {r['wall']:.3g} "
                  f"drone-steps/s wall, {r['cpu']:.3g} per CPU-second (its process busy "
                  f"{r['wall'] / r['cpu']:.0%} of the wall time)"
                  + (f"; the batch kernel {1 / batch / r['cpu']:.2f}x it per CPU-second"
                     if batch else ""))
        cf = max(cfs)  # the faster crazyflow run: the harder target
    print("\nverdict on issue #29's >= 5x crazyflow per CPU-second:")
    if batch is None or cf is None:
        print("  not decided in this run: it needs the batch kernel and crazyflow timed in the "
              "same process (drop --no-batch/--no-crazyflow; use crazyflow's interpreter)")
        return
    budget = 1 / (5 * cf)
    rest = batch - plant_aos  # the set-up around the compiled call included
    print(f"  against the faster crazyflow run ({cf:.3g} per CPU-second):")
    print(f"  5x allows {budget * 1e9:.1f} ns per vehicle-step; the batch kernel takes "
          f"{batch * 1e9:.1f} ns ({1 / batch / cf:.2f}x)")
    if plant:
        for key, what in (("soa", "the real body"), ("stub", "turbulence lookup stubbed")):
            proj = rest + plant[key]
            print(f"  the plant's RK4 as SoA ({what}, {plant[key] * 1e9:.1f} ns) + the rest "
                  f"as it is (with the set-up, {rest * 1e9:.1f} ns) = {proj * 1e9:.1f} ns -> "
                  f"{1 / proj / cf:.2f}x")
        need = budget - plant["stub"]
        if rest + plant["soa"] <= budget:
            print("  -> reachable with the SoA plant inside the batch kernel (not built here)")
        elif rest + plant["stub"] <= budget:
            print("  -> reachable only with the plant's turbulence lookup moved out of the "
                  "per-vehicle loop and the SoA plant inside the batch kernel (not built here)")
        elif need > 0:
            print(f"  -> not by the plant alone: even a vectorised plant leaves the rest at "
                  f"{rest * 1e9:.1f} ns, which would have to fall to {need * 1e9:.1f} ns "
                  f"({rest / need:.1f}x cheaper): the controller, sensor and engine step "
                  f"vectorised across vehicles too, i.e. the whole flight as an SoA kernel, a "
                  f"rewrite of the engine and of each law; not attempted in this time box")
        else:
            print(f"  -> not by the plant: the vectorised plant alone ({plant['stub'] * 1e9:.1f} "
                  f"ns) is over the budget")
    else:
        print(f"  the plant's RK4 alone allows {1 / plant_aos / cf:.2f}x; SoA was not tried on "
              f"it (the bare plant did not pay)")


if __name__ == "__main__":
    main()
