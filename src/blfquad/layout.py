"""Every packed vector of blfquad, declared once: its fields, their shapes, units and meaning.

A packed vector (a plant's state or parameters, a reference, a command, a controller's
parameters or memory, a sensor's or estimator's state, a world's obstacle table) is a flat
float64 array read by compiled code.  Its layout is declared once as a :class:`Layout` of
:class:`Field` s; the offsets are generated from that declaration (never counted by hand) and
bound to module-level ``int`` constants, which Numba freezes into the compiled code::

    MY_PARAMS = Layout("my.params", "Parameters of my_step", [
        Field("gain", 3, "1/s", "proportional gain per axis"),
        Field("mass", (), "kg", "nominal mass"),
    ])
    _GAIN, _MASS = MY_PARAMS.offsets("gain", "mass")
    _NP = MY_PARAMS.n

A field sized by the degrees of freedom of an Euler–Lagrange law uses :data:`DOF`; a last field
:data:`REST` takes the rest of the vector (another layout's block).  Every layout's table is in
``docs/layouts.md``.  The same declaration gives a documentation table (:meth:`Layout.table`) and
the C struct of the firmware port (:meth:`Layout.c_struct`).  The layouts shared across the package
live here; a layout private to one compiled law is declared in that law's module with the same
facility (every declaration registers itself in :data:`LAYOUTS`, which ``tests/test_records.py``
checks).  Nothing else indexes a packed vector by a hand-counted number (``tests/test_records.py``
scans the package for it).  All quantities are SI, angles in radians, world frame ENU (z up), body
frame FLU (x forward, y left, z up).

Quadrotor plant state ``x`` (length :data:`QX_N` = 17)
    ``p`` (3)  position of the body-frame origin O (the airframe's geometric centre, where
    motion capture puts its marker frame) in the world frame, m;
    ``v`` (3)  velocity of O in the world frame, m/s;
    ``quat`` (4)  attitude quaternion body -> world, scalar first ``(w, x, y, z)``;
    ``omega`` (3)  body angular velocity in body axes, rad/s;
    ``rotor`` (4)  rotor speeds, rad/s (always >= 0; spin direction is a vehicle parameter).

Quadrotor measurement ``y`` (length :data:`QY_N` = 13): the first 13 entries of the state, i.e.
what a motion-capture + IMU estimator reports (rotor speeds are not measured).

Quadrotor reference ``r`` (length :data:`QR_N` = 18): desired position and its first four
derivatives (m, m/s, m/s², m/s³, m/s⁴) then yaw, yaw rate and yaw acceleration.

Quadrotor command ``u`` (length :data:`QU_N` = 4), level *wrench*: collective thrust (N) along
body z, then body moments about O (N·m, body axes).

Quadrotor tracking error ``e`` (length :data:`QE_N` = 6): position error ``p - p_d`` (m) then the
attitude error of the controller's desired attitude (rad, see ``controllers.attitude``).

Euler–Lagrange (n-DoF) layouts are ``x = (q, qdot)`` (2n), ``r = (q_d, qdot_d, qddot_d)`` (3n),
command ``tau`` (n) and error ``q - q_d`` (n); see :func:`el_slices`.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

from numba import njit

from ._cache import lighten_gc_while_compiling

lighten_gc_while_compiling()  # before anything compiles: every compiled module imports this one

#: every declared layout by its key (``Layout.key``), in declaration order
LAYOUTS: dict[str, Layout] = {}

#: the symbol a field's shape may use for a size known only at run time (the DoF of an
#: Euler–Lagrange law); such a layout's offsets are polynomials in it (:meth:`Layout.coefficients`)
DOF = "n"
#: shape of a last field that takes the rest of the vector (its size is set by its own layout)
REST = "..."

_IDENT = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")
_DEGREE = 3  # coefficients kept per polynomial: c0 + c1 n + c2 n²


def _poly_mul(a, b):
    out = [0] * _DEGREE
    for i, x in enumerate(a):
        for j, y in enumerate(b):
            if x and y:
                if i + j >= _DEGREE:
                    raise ValueError(f"a field's size may be at most quadratic in {DOF!r}")
                out[i + j] += x * y
    return tuple(out)


def _poly_text(c) -> str:
    terms = [str(c[0])] if c[0] or not any(c[1:]) else []
    for k, v in enumerate(c[1:], 1):
        if v:
            terms.append(("" if v == 1 else str(v)) + DOF + ("" if k == 1 else f"^{k}"))
    return " + ".join(terms)


@dataclass(frozen=True)
class Field:
    """One named field of a packed vector.

    Parameters
    ----------
    name : str
        Identifier of the field (a valid C identifier: it names the C struct member).
    shape : int, str or tuple
        ``()`` a scalar, ``k`` or ``(k,)`` a vector, ``(r, c)`` a row-major matrix; an entry may
        be :data:`DOF` (``"n"``, the degrees of freedom, known at run time), and the last field
        of a layout may be :data:`REST` (``"..."``: the rest of the vector, another layout's).
    unit : str
        SI unit of the entries (``""`` dimensionless, ``"flag"`` a 0/1 switch, ``"code"`` an
        enumeration stored as a float).
    meaning : str
        What the field holds, in one line.
    """

    name: str
    shape: int | str | tuple = ()
    unit: str = ""
    meaning: str = ""

    def __post_init__(self):
        if not _IDENT.match(self.name):
            raise ValueError(f"field name {self.name!r} is not an identifier")
        if self.shape == REST:
            return
        shape = (self.shape,) if isinstance(self.shape, (int, str)) else tuple(self.shape)
        if any(not ((isinstance(d, int) and d >= 0) or d == DOF) for d in shape):
            raise ValueError(f"field {self.name!r}: shape {self.shape!r} must be non-negative "
                             f"ints or {DOF!r}")
        object.__setattr__(self, "shape", shape)

    @property
    def dims(self) -> tuple:
        """The shape as a tuple (``()`` for a scalar or a :data:`REST` field)."""
        return () if self.rest or not isinstance(self.shape, tuple) else self.shape

    @property
    def rest(self) -> bool:
        """True for a :data:`REST` field (size unknown to this layout)."""
        return self.shape == REST

    @property
    def size_coefficients(self) -> tuple[int, ...]:
        """The size as ``(c0, c1, c2)``: ``c0 + c1 n + c2 n²`` floats."""
        c: tuple[int, ...] = (1,) + (0,) * (_DEGREE - 1)
        for d in self.dims:
            c = _poly_mul(c, (0, 1, 0) if d == DOF else (d, 0, 0))
        return c

    @property
    def size(self) -> int:
        """Number of floats the field takes (1 for a scalar); needs a concrete shape."""
        c = self.size_coefficients
        if self.rest or any(c[1:]):
            raise TypeError(f"field {self.name!r} has shape {self.shape!r}: its size depends on "
                            f"{DOF!r}")
        return c[0]


class Layout:
    """A packed float64 vector declared as consecutive :class:`Field` s.

    Parameters
    ----------
    key : str
        Unique name of the layout (``"quadrotor.params"``); registers it in :data:`LAYOUTS`.
    title : str
        One line saying what the vector is and who reads it.
    fields : sequence of Field
        The fields, in storage order; offsets follow from their sizes.

    Raises
    ------
    ValueError
        On a repeated key or field name, or a :data:`REST` field that is not the last.

    Notes
    -----
    A layout whose shapes use :data:`DOF` has offsets that depend on ``n``: pass ``n=`` to
    :meth:`offset`, :meth:`slice`, :meth:`end` and :meth:`size_at`; compiled code evaluates
    :meth:`coefficients` with :func:`dof_offset`.
    """

    def __init__(self, key: str, title: str, fields):
        self.key = key
        self.title = title
        self.fields: tuple[Field, ...] = tuple(fields)
        self._offsets: dict[str, tuple[int, ...]] = {}
        off: tuple[int, ...] = (0,) * _DEGREE
        for i, f in enumerate(self.fields):
            if f.name in self._offsets:
                raise ValueError(f"layout {key!r}: field {f.name!r} declared twice")
            if f.rest and i != len(self.fields) - 1:
                raise ValueError(f"layout {key!r}: only the last field may be {REST!r}")
            self._offsets[f.name] = off
            if not f.rest:
                off = tuple(x + y for x, y in zip(off, f.size_coefficients))
        self._size = off
        self.symbolic = any(any(c[1:]) for c in self._offsets.values()) or any(off[1:])
        self.open = bool(self.fields) and self.fields[-1].rest
        if key in LAYOUTS:
            raise ValueError(f"layout {key!r} declared twice")
        LAYOUTS[key] = self

    def __repr__(self) -> str:
        return f"Layout({self.key!r}, fields={[f.name for f in self.fields]})"

    def _at(self, c, n, what) -> int:
        if any(c[1:]):
            if n is None:
                raise TypeError(f"layout {self.key!r}: {what} depends on {DOF!r}; pass n=")
            return c[0] + n * (c[1] + n * c[2])
        return c[0]

    @property
    def n(self) -> int:
        """Number of floats (of the declared fields; a :data:`REST` tail adds its own)."""
        return self._at(self._size, None, "the size")

    @property
    def size_coefficients(self) -> tuple[int, ...]:
        """The size of the declared fields as ``(c0, c1, c2)``: ``c0 + c1 n + c2 n²`` floats."""
        return self._size

    def size_at(self, n: int) -> int:
        """Number of floats of the declared fields for ``n`` degrees of freedom."""
        return self._at(self._size, n, "the size")

    def field(self, name: str) -> Field:
        """The field ``name`` (``KeyError`` naming the layout's fields if there is none)."""
        for f in self.fields:
            if f.name == name:
                return f
        raise KeyError(f"layout {self.key!r} has no field {name!r}; fields: "
                       f"{', '.join(f.name for f in self.fields)}")

    def coefficients(self, name: str) -> tuple[int, ...]:
        """Offset of field ``name`` as ``(c0, c1, c2)``, ``c0 + c1 n + c2 n²`` (for compiled
        code)."""
        self.field(name)
        return self._offsets[name]

    def offset(self, name: str, n: int | None = None) -> int:
        """Index of the first float of field ``name`` (for ``n`` DoF if the layout has them)."""
        return self._at(self.coefficients(name), n, f"the offset of {name!r}")

    def offsets(self, *names: str) -> tuple[int, ...]:
        """:meth:`offset` of each of ``names`` (``_A, _B = LAYOUT.offsets("a", "b")``)."""
        return tuple(self.offset(name) for name in names)

    def size(self, name: str, n: int | None = None) -> int:
        """Number of floats of field ``name``."""
        return self._at(self.field(name).size_coefficients, n, f"the size of {name!r}")

    def end(self, name: str, n: int | None = None) -> int:
        """One past the last float of field ``name``."""
        return self.offset(name, n) + self.size(name, n)

    def slice(self, name: str, n: int | None = None) -> slice:
        """``slice(offset, end)`` of field ``name`` (for Python code; compiled code reads ints)."""
        if self.field(name).rest:
            return slice(self.offset(name, n), None)
        return slice(self.offset(name, n), self.end(name, n))

    def table(self) -> str:
        """The layout as a Markdown table: offset, field, shape, unit, meaning."""
        size = _poly_text(self._size) + (" + the rest" if self.open else "")
        rows = [f"**{self.key}** ({size} floats): {self.title}", "",
                "| offset | field | shape | unit | meaning |", "|---|---|---|---|---|"]
        for f in self.fields:
            off = self._offsets[f.name]
            if f.rest:
                where, shape = f"{_poly_text(off)}:", "rest"
            else:
                end = tuple(x + y for x, y in zip(off, f.size_coefficients))
                scalar = not f.dims
                where = _poly_text(off) if scalar else f"{_poly_text(off)}:{_poly_text(end)}"
                shape = "scalar" if scalar else " x ".join(map(str, f.dims))
            rows.append(f"| {where} | `{f.name}` | {shape} | {f.unit or '-'} | {f.meaning} |")
        return "\n".join(rows) + "\n"

    def c_struct(self, name: str, n: int | None = None) -> str:
        """A C99 ``typedef struct`` with one ``float`` member (or array) per field.

        Parameters
        ----------
        name : str
            The C type name.
        n : int, optional
            The degrees of freedom, for a layout whose shapes use :data:`DOF`.

        Returns
        -------
        str
            The declaration; each member carries a comment with its unit and meaning, a
            :data:`REST` field is a flexible array member, and the struct's size in floats is
            checked at compile time against the declaration.
        """
        if not _IDENT.match(name):
            raise ValueError(f"C type name {name!r} is not an identifier")
        size = self._at(self._size, n, "the size")
        lines = [f"/* {self.key}: {_c_comment(self.title)} ({size} floats"
                 + (" + the rest" if self.open else "") + ") */", "typedef struct {"]
        for f in self.fields:
            note = "; ".join(x for x in (f.unit, f.meaning) if x)
            if f.rest:
                lines.append(f"    float {f.name}[];  /* {_c_comment(note)} */")
                continue
            if self._at(f.size_coefficients, n, "a size") == 0:
                continue  # C has no empty arrays; the field takes no float
            dims = "".join(f"[{n if d == DOF else d}]" for d in f.dims)
            lines.append(f"    float {f.name}{dims};  /* {_c_comment(note)} */")
        lines.append(f"}} {name};")
        lines.append(f"typedef char {name}_has_{size}_floats"
                     f"[(sizeof({name}) == {size} * sizeof(float)) ? 1 : -1];")
        return "\n".join(lines) + "\n"


def _c_comment(text: str) -> str:
    """``text`` safe inside a C block comment."""
    return text.replace("*/", "* /").replace("/*", "/ *")


@njit(cache=True, inline="always")
def dof_offset(c, n):
    """``c[0] + n (c[1] + n c[2])``: an offset of :meth:`Layout.coefficients` for ``n`` DoF."""
    return c[0] + n * (c[1] + n * c[2])


def tables() -> str:
    """The Markdown tables of every layout declared so far (modules declare theirs on import),
    sorted by key."""
    return "\n".join(LAYOUTS[k].table() for k in sorted(LAYOUTS))


# --- quadrotor plant state --------------------------------------------------------------
QUAD_STATE = Layout("quadrotor.state", "quadrotor plant state x", [
    Field("pos", 3, "m", "position of the body-frame origin O, world frame"),
    Field("vel", 3, "m/s", "velocity of O, world frame"),
    Field("quat", 4, "", "attitude quaternion body -> world, scalar first (w, x, y, z)"),
    Field("omega", 3, "rad/s", "body angular velocity, body axes"),
    Field("rotor", 4, "rad/s", "rotor speeds (>= 0)"),
])
QX_POS = QUAD_STATE.slice("pos")
QX_VEL = QUAD_STATE.slice("vel")
QX_QUAT = QUAD_STATE.slice("quat")
QX_OMEGA = QUAD_STATE.slice("omega")
QX_ROTOR = QUAD_STATE.slice("rotor")
QX_N = QUAD_STATE.n
#: scalar index helpers used inside compiled code (numba handles ints best)
QX_P0, QX_Q0 = QUAD_STATE.offsets("pos", "quat")
QX_V0, QX_W0, QX_ROTOR0 = QUAD_STATE.offsets("vel", "omega", "rotor")

#: Lanes of a structure-of-arrays block (``sim.engine.run_blocks``): component ``i`` of lane
#: ``b`` of a block's flat array at ``i * SOA_BLOCK + b``.  32 doubles a row: four AVX-512
#: vectors, and a quadrotor block's RK4 working set (about 46 kB) fits a 48 kB level-1 cache
#: (docs/batch.md).
SOA_BLOCK = 32

# --- quadrotor with a cable-suspended payload (models.slung) ------------------------------
# The quadrotor's 17 entries first, unchanged (sensors, controllers, worlds and results read
# them), then the payload's; the two flags have zero derivative (the post-step switches them).
SLUNG_STATE = Layout("slung.state", "cable-suspended payload plant state x", [
    *QUAD_STATE.fields,
    Field("load_pos", 3, "m", "payload (point mass) position, world frame"),
    Field("load_vel", 3, "m/s", "payload velocity, world frame"),
    Field("cable_taut", (), "flag", "1 the cable is taut (the constraint holds), 0 slack"),
    Field("load_grounded", (), "flag", "1 the payload rests on the ground, 0 in the air"),
])
SX_N = SLUNG_STATE.n

# --- quadrotor measurement ----------------------------------------------------------------
QUAD_MEASUREMENT = Layout("quadrotor.measurement",
                          "quadrotor measurement y: the state without the rotor speeds",
                          QUAD_STATE.fields[:-1])
QY_N = QUAD_MEASUREMENT.n

# --- quadrotor reference --------------------------------------------------------------------
QUAD_REFERENCE = Layout("quadrotor.reference", "quadrotor reference r", [
    Field("pos", 3, "m", "desired position"),
    Field("vel", 3, "m/s", "its first derivative"),
    Field("acc", 3, "m/s^2", "second derivative"),
    Field("jerk", 3, "m/s^3", "third derivative"),
    Field("snap", 3, "m/s^4", "fourth derivative"),
    Field("yaw", (), "rad", "desired yaw"),
    Field("yaw_rate", (), "rad/s", "its derivative"),
    Field("yaw_acc", (), "rad/s^2", "its second derivative"),
])
QR_POS = QUAD_REFERENCE.slice("pos")
QR_VEL = QUAD_REFERENCE.slice("vel")
QR_ACC = QUAD_REFERENCE.slice("acc")
QR_JERK = QUAD_REFERENCE.slice("jerk")
QR_SNAP = QUAD_REFERENCE.slice("snap")
QR_YAW = QUAD_REFERENCE.offset("yaw")
QR_YAW_RATE = QUAD_REFERENCE.offset("yaw_rate")
QR_YAW_ACC = QUAD_REFERENCE.offset("yaw_acc")
QR_N = QUAD_REFERENCE.n
#: first index of each derivative block, for compiled code
QR_P0, QR_V0, QR_A0 = QR_POS.start, QR_VEL.start, QR_ACC.start
QR_J0, QR_S0 = QR_JERK.start, QR_SNAP.start

# --- quadrotor command (wrench level) ---------------------------------------------------
QUAD_COMMAND = Layout("quadrotor.command", "quadrotor command u, wrench level", [
    Field("thrust", (), "N", "collective thrust along body z"),
    Field("moment", 3, "N m", "body moments about O, body axes"),
])
QU_THRUST = QUAD_COMMAND.offset("thrust")
QU_MOMENT = QUAD_COMMAND.slice("moment")
QU_M0 = QU_MOMENT.start
QU_N = QUAD_COMMAND.n

# --- quadrotor tracking error ------------------------------------------------------------
QUAD_ERROR = Layout("quadrotor.error", "quadrotor tracking error e", [
    Field("pos", 3, "m", "position error p - p_d"),
    Field("att", 3, "rad", "attitude error of the controller's desired attitude"),
])
QE_POS = QUAD_ERROR.slice("pos")
QE_ATT = QUAD_ERROR.slice("att")
QE_ATT0 = QE_ATT.start
QE_N = QUAD_ERROR.n
QE_NAMES = ("x", "y", "z", "phi", "theta", "psi")
#: names of the velocity (m/s) and Euler-rate (rad/s) errors, in the order of ``QE_NAMES``
QE_RATE_NAMES = ("vx", "vy", "vz", "phi_rate", "theta_rate", "psi_rate")

# --- quadrotor plant parameter vector ------------------------------------------------------
# Composite (airframe + payload) rigid body: mass, COM offset from O in body axes, inertia
# about the COM in body axes and its inverse, then rotor and aerodynamic constants, then the
# exogenous inputs (wind velocity, external force / torque) that events may change.
QUAD_PARAMS = Layout("quadrotor.params", "quadrotor plant parameters (composite rigid body)", [
    Field("mass", (), "kg", "airframe + payload mass"),
    Field("com", 3, "m", "centre of mass from O, body axes"),
    Field("inertia", (3, 3), "kg m^2", "inertia about the COM, body axes, row-major"),
    Field("inertia_inv", (3, 3), "1/(kg m^2)", "its inverse"),
    Field("gravity", (), "m/s^2", "gravitational acceleration"),
    Field("kf", (), "N/(rad/s)^2", "thrust = kf * w**2"),
    Field("km", (), "m", "reaction torque = km * thrust"),
    Field("tau_up", (), "s", "motor time constant when speeding up"),
    Field("tau_down", (), "s", "motor time constant when slowing down"),
    Field("w_min", (), "rad/s", "smallest rotor speed"),
    Field("w_max", (), "rad/s", "largest rotor speed"),
    Field("rotor_drag", (), "N/(rad/s)/(m/s)", "H-force coefficient"),
    Field("roll_moment", (), "N m/(rad/s)/(m/s)", "rolling-moment coefficient"),
    Field("rotor_pos", (4, 3), "m", "hub positions from O, body axes"),
    Field("rotor_dir", 4, "", "+1 counter-clockwise, -1 clockwise seen from above"),
    Field("wind", 3, "m/s", "wind velocity, world frame"),
    Field("force_ext", 3, "N", "external force on the COM, world frame"),
    Field("torque_ext", 3, "N m", "external torque, body axes"),
    Field("rotor_eff", 4, "", "thrust efficiency of each rotor, 1 healthy, 0 lost (faults)"),
    Field("rotor_stuck", 4, "rad/s", "speed a stuck rotor is driven to whatever its command; "
          "-1: free (faults)"),
    # options of identified models (drone-models' Crazyflies); all 0 = off, the plain model
    Field("kf_lin", (), "N/(rad/s)", "thrust's linear term: thrust = kf w^2 + kf_lin w + kf_0"),
    Field("kf_0", (), "N", "thrust's constant term"),
    Field("torque_poly", 3, "N m, N m/(rad/s), N m/(rad/s)^2",
          "reaction torque c0 + c1 w + c2 w^2 (used when torque_mode is 1)"),
    Field("torque_mode", (), "code", "0: reaction torque km * thrust; 1: torque_poly"),
    Field("speed_coupling", 2, "1/(rad/s)",
          "kappa up/down: w' = (c - w)(1 + kappa (c + w - 2 w_ref)) / tau"),
    Field("w_ref", (), "rad/s", "speed at which tau_up/tau_down are the rotors' time constants"),
    Field("linear_drag", 3, "N/(m/s)", "body drag -d_k v_k on O's airspeed, body axes"),
    Field("rotor_inertia", (), "kg m^2", "each rotor's inertia about its axis (gyroscopic)"),
    # a turbulence table (models.turbulence) as a tail of the vector, after every fixed field of
    # the plant (a plant that extends this layout appends it after its own); 0 = no turbulence
    Field("turb_start", (), "index", "where the turbulence table (rows x 3, world m/s, "
          "row-major) starts in the vector; 0: none"),
    Field("turb_rate", (), "Hz", "rows of the turbulence table per second"),
    Field("turb_rows", (), "", "rows of the turbulence table (held after the last)"),
    Field("turb_t0", (), "s", "time of the turbulence table's first row"),
])
QP_MASS = QUAD_PARAMS.offset("mass")
QP_COM = QUAD_PARAMS.slice("com")
QP_INERTIA = QUAD_PARAMS.slice("inertia")  # row-major 3x3, about the COM
QP_INERTIA_INV = QUAD_PARAMS.slice("inertia_inv")
QP_GRAVITY = QUAD_PARAMS.offset("gravity")
QP_KF = QUAD_PARAMS.offset("kf")
QP_KM = QUAD_PARAMS.offset("km")
QP_TAU_UP = QUAD_PARAMS.offset("tau_up")
QP_TAU_DOWN = QUAD_PARAMS.offset("tau_down")
QP_W_MIN = QUAD_PARAMS.offset("w_min")
QP_W_MAX = QUAD_PARAMS.offset("w_max")
QP_ROTOR_DRAG = QUAD_PARAMS.offset("rotor_drag")
QP_ROLL_MOMENT = QUAD_PARAMS.offset("roll_moment")
QP_ROTOR_POS = QUAD_PARAMS.slice("rotor_pos")  # 4 x 3 row-major
QP_ROTOR_DIR = QUAD_PARAMS.slice("rotor_dir")
QP_WIND = QUAD_PARAMS.slice("wind")
QP_FORCE_EXT = QUAD_PARAMS.slice("force_ext")
QP_TORQUE_EXT = QUAD_PARAMS.slice("torque_ext")
QP_ROTOR_EFF = QUAD_PARAMS.slice("rotor_eff")
QP_N = QUAD_PARAMS.n
#: first index of each vector field, for compiled code
QP_I0, QP_IINV0, QP_RP0, QP_RD0 = QUAD_PARAMS.offsets("inertia", "inertia_inv", "rotor_pos",
                                                      "rotor_dir")
QP_WIND0, QP_F0, QP_T0, QP_COM0 = QUAD_PARAMS.offsets("wind", "force_ext", "torque_ext", "com")
QP_EFF0 = QUAD_PARAMS.offset("rotor_eff")
QP_ROTOR_STUCK = QUAD_PARAMS.slice("rotor_stuck")
QP_STUCK0 = QUAD_PARAMS.offset("rotor_stuck")
QP_KF_LIN = QUAD_PARAMS.offset("kf_lin")
QP_KF_0 = QUAD_PARAMS.offset("kf_0")
QP_TORQUE_POLY = QUAD_PARAMS.slice("torque_poly")
QP_TQ0 = QP_TORQUE_POLY.start
QP_TORQUE_MODE = QUAD_PARAMS.offset("torque_mode")
QP_SPEED_COUPLING = QUAD_PARAMS.slice("speed_coupling")
QP_KAPPA0 = QP_SPEED_COUPLING.start
QP_W_REF = QUAD_PARAMS.offset("w_ref")
QP_LINEAR_DRAG = QUAD_PARAMS.slice("linear_drag")
QP_LD0 = QP_LINEAR_DRAG.start
QP_ROTOR_INERTIA = QUAD_PARAMS.offset("rotor_inertia")
QP_TURB_START, QP_TURB_RATE, QP_TURB_ROWS, QP_TURB_T0 = QUAD_PARAMS.offsets(
    "turb_start", "turb_rate", "turb_rows", "turb_t0")

# --- rotor allocation parameter vector ------------------------------------------------------
# Maps a wrench command to rotor-speed commands: w^2 = A_inv @ (T, Mx, My, Mz), then keeps
# every w^2 in [w_min^2, w_max^2] the way QA_MODE says (blfquad.models.rotors).  With a thrust
# polynomial kf w^2 + kf_lin w + kf_0 the algebra is the same in the virtual speed v, v^2 = g(w)
# = w^2 + b1 w + b0 (thrust kf v^2), and w = g^-1(v^2) is the last step.
ALLOCATION = Layout("rotors.allocation", "rotor allocation parameters (wrench -> rotor speeds)", [
    Field("ainv", (4, 4), "", "wrench -> w^2, row-major"),
    Field("a", (4, 4), "", "w^2 -> wrench, row-major (to report the clipped wrench)"),
    Field("w_min", (), "rad/s", "smallest (virtual) rotor speed sqrt(g(w_min))"),
    Field("w_max", (), "rad/s", "largest (virtual) rotor speed sqrt(g(w_max))"),
    Field("mode", (), "code", "QA_MODE_CLIP or QA_MODE_ATTITUDE_PRIORITY"),
    Field("thrust_poly", 2, "rad/s, (rad/s)^2",
          "(kf_lin/kf, kf_0/kf): rotor speed w = g^-1(v^2) of the virtual speed v, "
          "g(w) = w^2 + b1 w + b0; both 0: w = v"),
])
QA_AINV = ALLOCATION.slice("ainv")
QA_A = ALLOCATION.slice("a")
QA_W_MIN = ALLOCATION.offset("w_min")
QA_W_MAX = ALLOCATION.offset("w_max")
QA_MODE = ALLOCATION.offset("mode")
QA_THRUST_POLY = ALLOCATION.slice("thrust_poly")
QA_TP0 = QA_THRUST_POLY.start
QA_N = ALLOCATION.n
QA_AINV0, QA_A0 = QA_AINV.start, QA_A.start
#: values of ``ap[QA_MODE]``: clip each rotor's w^2 alone / keep roll-pitch, then yaw
QA_MODE_CLIP = 0.0
QA_MODE_ATTITUDE_PRIORITY = 1.0

# --- actuator saturation statistics (float vector filled by the engine) -------------------
SATURATION = Layout("rotors.saturation", "actuator saturation statistics, filled by the engine", [
    Field("steps", (), "", "control steps in which at least one command was clipped"),
    Field("sum", (), "N, N m", "sum over control steps of the clipped wrench norm (mixed units)"),
    Field("max", (), "N", "largest clipped thrust magnitude in one step"),
    Field("calls", (), "", "control steps seen"),
])
SAT_STEPS = SATURATION.offset("steps")
SAT_SUM = SATURATION.offset("sum")
SAT_MAX = SATURATION.offset("max")
SAT_CALLS = SATURATION.offset("calls")
SAT_N = SATURATION.n

# --- engage: the reference blended from the measured start (sim.engage) ---------------------
# Parameter vector of the blend: its time T (s), its order n (the blend matches the offset's
# derivatives 0..n at the start and ends on zero with them at T: n = 2 quintic, C²; n = 3 septic,
# C³), then the Hermite basis H_j(s) = sum_k QG_COEF[j, k] s^k, s = (t - t_engage)/T, of the
# offset o(t) = sum_j delta_j T^j H_j(s), (QG_ORDERS x QG_DEGREE) row-major.
QG_ORDERS = 4  # offset derivatives matched at the start: 0..3 (at most)
QG_DEGREE = 8  # polynomial coefficients per basis function (degree 7 at most)
QG_CHANNELS = 4  # x, y, z, yaw
ENGAGE = Layout("engage.params", "parameters of the engage blend", [
    Field("t", (), "s", "blend time T"),
    Field("order", (), "", "derivatives matched at the start (2 or 3)"),
    Field("coef", (QG_ORDERS, QG_DEGREE), "", "Hermite basis coefficients, row-major"),
])
QG_T = ENGAGE.offset("t")
QG_ORDER = ENGAGE.offset("order")
QG_COEF0 = ENGAGE.offset("coef")
QG_N = ENGAGE.n
# The offsets the engine measures at engage (a local vector of the run): the engage time (s),
# then delta_j[c] at index QG_DELTA0 + QG_CHANNELS * j + c for the channels x, y, z (m and
# their derivatives) and yaw (rad and its derivatives).
ENGAGE_OFFSET = Layout("engage.offset", "the offsets measured at engage", [
    Field("t_start", (), "s", "engage time"),
    Field("delta", (QG_ORDERS, QG_CHANNELS), "m, rad (and derivatives)",
          "derivative j of the offset of channel c (x, y, z, yaw), row-major"),
])
QG_T_START = ENGAGE_OFFSET.offset("t_start")
QG_DELTA0 = ENGAGE_OFFSET.offset("delta")
QG_OFFSET_N = ENGAGE_OFFSET.n


def el_slices(n: int) -> dict[str, slice]:
    """Slices of the n-DoF Euler–Lagrange layouts.

    Parameters
    ----------
    n : int
        Number of degrees of freedom.

    Returns
    -------
    dict
        ``q``, ``qdot`` into the state (2n); ``q_d``, ``qdot_d``, ``qddot_d`` into the
        reference (3n).
    """
    return {
        "q": slice(0, n),
        "qdot": slice(n, 2 * n),
        "q_d": slice(0, n),
        "qdot_d": slice(n, 2 * n),
        "qddot_d": slice(2 * n, 3 * n),
    }
