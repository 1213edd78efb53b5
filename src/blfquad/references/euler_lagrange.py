"""Joint-space references for n-DoF Euler–Lagrange systems (layout ``(q_d, q̇_d, q̈_d)``)."""

from __future__ import annotations

import numpy as np
from numba import njit

from .base import Reference


@njit(cache=True)
def sinusoid_ref(t, rp, r):
    """``q_d = c + a sin(ω t)`` per joint with its exact first and second derivatives.

    ``rp`` is ``(c (n), a (n), ω (n))``; ``r`` is ``(q_d, q̇_d, q̈_d)`` (3n).
    """
    n = rp.shape[0] // 3
    for i in range(n):
        c = rp[i]
        a = rp[n + i]
        w = rp[2 * n + i]
        s = np.sin(w * t)
        r[i] = c + a * s
        r[n + i] = a * w * np.cos(w * t)
        r[2 * n + i] = -a * w * w * s


class SinusoidReference(Reference):
    """Per-joint sinusoid ``q_d,i(t) = offset_i + amplitude_i sin(omega_i t)``.

    Parameters
    ----------
    offset : float or array_like, shape (n,)
        rad.
    amplitude : float or array_like, shape (n,)
        rad.
    omega : float or array_like, shape (n,)
        rad/s, >= 0.
    n : int, optional
        Number of joints when every argument is a scalar (default 2, the thesis's manipulator).

    Examples
    --------
    The thesis's asymmetric-constraint reference ``q_d = -0.02 + sin t`` on both joints:

    >>> ref = SinusoidReference(offset=-0.02, amplitude=1.0, omega=1.0)
    >>> ref.evaluate(0.0)  # q_d, q̇_d, q̈_d of both joints at t = 0
    array([-0.02, -0.02,  1.  ,  1.  , -0.  , -0.  ])
    """

    plant_kind = "euler_lagrange"

    def __init__(self, offset=0.0, amplitude=1.0, omega=1.0, n: int | None = None):
        arrays = [np.asarray(v, float) for v in (offset, amplitude, omega)]
        sizes = {a.size for a in arrays if a.ndim > 0}
        if len(sizes) > 1:
            raise ValueError(f"SinusoidReference: offset, amplitude and omega must have the same "
                             f"length, got {[a.shape for a in arrays]}")
        size = sizes.pop() if sizes else (2 if n is None else int(n))
        if n is not None and int(n) != size:
            raise ValueError(f"SinusoidReference.n = {n} does not match the arrays' length {size}")
        if size < 1:
            raise ValueError(f"SinusoidReference needs at least one joint, got n = {size}")
        names = ("offset", "amplitude", "omega")
        vals = []
        for name, a in zip(names, arrays):
            a = np.broadcast_to(a, (size,)).astype(float)
            if not np.all(np.isfinite(a)):
                raise ValueError(f"SinusoidReference.{name} must be finite, got {a.tolist()}")
            vals.append(a)
        if np.any(vals[2] < 0):
            raise ValueError(f"SinusoidReference.omega must be >= 0 rad/s, got {vals[2].tolist()}")
        self.offset, self.amplitude, self.omega = vals
        self.n = size
        self.size = 3 * size

    @property
    def fn(self):
        return sinusoid_ref

    def params(self) -> np.ndarray:
        return np.concatenate([self.offset, self.amplitude, self.omega])
