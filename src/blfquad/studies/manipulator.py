"""The chapter-2 study: BLF against a similarly tuned PID on the thesis's 2-DoF manipulator.

Three studies, as library functions returning typed results:

:func:`symmetric_study`
    ``q_d = sin t`` on both joints, ``|z1,i| < k_b = 0.06 rad`` (thesis Fig. 2.1).
:func:`asymmetric_study`
    ``q_d = -0.02 + sin t``, ``-k_a < z1,i < k_b`` with ``k_a = 0.06``, ``k_b = 0.1 rad``
    (Fig. 2.2).
:func:`gain_study`
    The asymmetric case with several ``(K1, K2)`` pairs, each against the PID matched to it
    (Fig. 2.3).

Set-up common to all (choices of this project; the thesis prints none of them):

* plant: :class:`~blfquad.models.manipulator.ManipulatorPlant` exactly as printed (printed
  Coriolis matrix, Coulomb friction ``0.5 sgn q̇``, disturbance ``0.5 sin 0.5t`` N·m);
* controllers' model: the same manipulator *without* the disturbance (it is unknown to them);
* initial state: the arm at rest at ``q = 0`` — the start the thesis's ``-0.02`` offset suggests,
  since it puts the asymmetric case's initial error at ``+0.02 rad``, inside ``(-0.06, 0.1)``.
  Initial errors: ``z1(0) = (0, 0)`` rad (symmetric) or ``(0.02, 0.02)`` rad (asymmetric), and
  ``ż1(0) = -q̇_d(0) = (-1, -1)`` rad/s in both;
* BLF gains :data:`~blfquad.controllers.blf.DEFAULT_K1`, :data:`~blfquad.controllers.blf.
  DEFAULT_K2`; PID: :meth:`~blfquad.controllers.pid.ComputedTorquePID.matched_to` (the BLF's
  linearisation at ``z = 0`` on the tighter side, ``Ki = 0``);
* 20 s at 1 kHz (RK4 physics, control every physics step), recorded at 1 kHz.

Expect short error spikes where a joint velocity crosses zero (t ≈ π/2 + kπ): the controllers
cancel the Coulomb friction with the sign of the *sampled* velocity, held for a control period,
while the plant's friction flips inside the step; the mismatch (up to 2 × 0.5 N·m) makes the joint
stick briefly (sliding on ``q̇ = 0``).  It is the same for both controllers and persists, with
the same size, at 20 kHz physics and control rates: a property of discontinuous friction under
sampled compensation, not of the step size.

The PID is flown with the study's bounds monitored (``simulate(..., bounds=...)``) so its
violations are measured without stopping it; the BLF stops at a violation because its law is
undefined there.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from .. import layout as L
from ..analysis.metrics import ComponentMetrics, error_metrics
from ..controllers.base import Controller
from ..controllers.blf import DEFAULT_K1, DEFAULT_K2, AsymmetricBLF, BLFController, SymmetricBLF
from ..controllers.pid import ComputedTorquePID
from ..models.manipulator import ManipulatorConfig, ManipulatorPlant
from ..references.euler_lagrange import SinusoidReference
from ..sim.result import OutcomeKind, SimResult
from ..sim.simulate import simulate

HORIZON = 20.0  # s
PHYSICS_RATE = 1000  # Hz
ERROR_NAMES = ("q1", "q2")
SYM_KB = 0.06  # rad, thesis ch. 2
ASYM_KB = 0.1  # rad
ASYM_KA = 0.06  # rad
ASYM_OFFSET = -0.02  # rad, offset of the asymmetric case's reference
#: Gain pairs of the gain study: the defaults scaled by 0.1, 0.3, 1 and 3 (both gains together),
#: spanning soft to stiff loops (linearised ω_n ≈ 17 ... 51 rad/s on the k_a = 0.06 rad side).
GAIN_SCALES = (0.1, 0.3, 1.0, 3.0)
DEFAULT_GAIN_PAIRS = tuple((DEFAULT_K1 * s, DEFAULT_K2 * s) for s in GAIN_SCALES)


@dataclass(frozen=True)
class ControllerRun:
    """One controller flown in a study.

    Attributes
    ----------
    label : str
        Display label (e.g. ``"BLF"``, ``"PID (matched)"``).
    controller : Controller
    result : SimResult
    metrics : list of ComponentMetrics
        One per joint, errors in rad.
    gains : dict
        The controller's gains (lists per joint) for tables and files.
    """

    label: str
    controller: Controller
    result: SimResult
    metrics: list[ComponentMetrics]
    gains: dict

    @property
    def stayed_inside(self) -> bool:
        """Completed the horizon without reaching any bound."""
        return self.result.outcome.kind is OutcomeKind.COMPLETED and not any(
            m.left_bounds for m in self.metrics)

    def rows(self, study: str) -> list[dict]:
        """Table rows, one per joint."""
        out = []
        for j, m in enumerate(self.metrics):
            row = {"study": study, "controller": self.label,
                   "gains": ", ".join(f"{k}={v[j]:.6g}" for k, v in self.gains.items()),
                   "joint": m.name}
            row.update(m.as_dict())
            row.pop("name")
            row["bounds"] = f"({m.lower:g}, {m.upper:g})"
            row["outcome"] = self.result.outcome.kind.value
            out.append(row)
        return out


@dataclass(frozen=True)
class StudyResult:
    """A BLF-versus-PID comparison (or a set of them) on one case.

    Attributes
    ----------
    name : str
        ``"manipulator-sym"``, ``"manipulator-asym"`` or ``"manipulator-gains"``.
    description : str
    lower, upper : ndarray, shape (2,)
        The error bounds, rad.
    x0 : ndarray, shape (4,)
        Initial plant state ``(q, q̇)``.
    initial_error : ndarray, shape (2, 2)
        Rows ``z1(0)`` (rad) and ``ż1(0)`` (rad/s).
    duration : float
        s.
    physics_rate : int
        Hz.
    runs : tuple of ControllerRun
    """

    name: str
    description: str
    lower: np.ndarray
    upper: np.ndarray
    x0: np.ndarray
    initial_error: np.ndarray
    duration: float
    physics_rate: int
    runs: tuple[ControllerRun, ...]
    notes: dict = field(default_factory=dict)

    def rows(self) -> list[dict]:
        """Table rows: one per controller and joint."""
        return [row for run in self.runs for row in run.rows(self.name)]

    def summary(self) -> dict:
        """Metadata and the per-run facts (for the JSON file)."""
        return {
            "study": self.name,
            "description": self.description,
            "bounds_rad": {"lower": self.lower, "upper": self.upper},
            "x0": self.x0,
            "initial_error": {"z1_rad": self.initial_error[0],
                              "z1dot_rad_s": self.initial_error[1]},
            "duration_s": self.duration,
            "physics_rate_hz": self.physics_rate,
            "runs": [
                {"label": r.label, "gains": r.gains, "outcome": str(r.result.outcome),
                 "stayed_inside": r.stayed_inside,
                 "metrics": [m.as_dict() for m in r.metrics]}
                for r in self.runs
            ],
            **self.notes,
        }


def _gains_of(c: Controller) -> dict:
    if isinstance(c, BLFController):
        return {"K1": c.K1.tolist(), "K2": c.K2.tolist()}
    if isinstance(c, ComputedTorquePID):
        return {"Kp": c.kp.tolist(), "Kd": c.kd.tolist(), "Ki": c.ki.tolist()}
    return {}


def fly(plant, controller: Controller, reference, x0, duration: float, bounds,
        physics_rate: int = PHYSICS_RATE, label: str | None = None) -> ControllerRun:
    """Fly one controller with the study's bounds monitored and compute its metrics."""
    res = simulate(plant, controller, reference, x0, duration, physics_rate=physics_rate,
                   bounds=bounds, record_rate="full")  # the metrics are of every step
    return ControllerRun(label or controller.name, controller, res,
                         error_metrics(res, names=ERROR_NAMES, units="rad"), _gains_of(controller))


def _check_duration(duration, physics_rate):
    d = float(duration)
    if not np.isfinite(d) or d <= 0:
        raise ValueError(f"duration must be a finite number of seconds > 0, got {duration!r}")
    if int(physics_rate) != physics_rate or physics_rate <= 0:
        raise ValueError(f"physics_rate must be a positive integer (Hz), got {physics_rate!r}")
    return d


def _initial(reference, x0):
    x0 = np.zeros(4) if x0 is None else np.asarray(x0, float)
    if x0.shape != (4,):
        raise ValueError(f"x0 must be (q1, q2, q1dot, q2dot), shape (4,), got {x0.shape}")
    r0 = reference.evaluate(0.0)
    s = L.el_slices(2)
    return x0, np.array([x0[s["q"]] - r0[s["q_d"]], x0[s["qdot"]] - r0[s["qdot_d"]]])


def _compare(name, description, blf: BLFController, reference, duration, physics_rate, x0,
             plant_config) -> StudyResult:
    duration = _check_duration(duration, physics_rate)
    plant = ManipulatorPlant(plant_config)
    x0, z0 = _initial(reference, x0)
    lo, hi = blf.error_bounds()
    pid = ComputedTorquePID.matched_to(blf)
    runs = (fly(plant, blf, reference, x0, duration, (lo, hi), physics_rate, "BLF"),
            fly(plant, pid, reference, x0, duration, (lo, hi), physics_rate, "PID (matched)"))
    return StudyResult(name, description, lo, hi, x0, z0, duration, int(physics_rate), runs,
                       notes={"plant": plant_config_dict(plant.config),
                              "nominal": plant_config_dict(blf.nominal)})


def plant_config_dict(cfg) -> dict:
    """A configuration as a plain dict (for the JSON record)."""
    if isinstance(cfg, ManipulatorConfig):
        return {k: getattr(cfg, k) for k in cfg.__dataclass_fields__}
    return {"type": type(cfg).__name__}


def symmetric_study(duration: float = HORIZON, physics_rate: int = PHYSICS_RATE,
                    K1=DEFAULT_K1, K2=DEFAULT_K2, x0=None,
                    plant_config: ManipulatorConfig | None = None,
                    nominal: ManipulatorConfig | None = None) -> StudyResult:
    """Symmetric-bound case of chapter 2: ``q_d = sin t``, ``k_b = 0.06 rad``, BLF vs PID.

    Parameters
    ----------
    duration : float, default 20
        s.
    physics_rate : int, default 1000
        Hz.
    K1, K2 : float or array_like (2,)
        BLF gains (rad⁻²·s⁻¹, s⁻¹); the PID is matched to them.
    x0 : array_like (4,), optional
        Initial ``(q, q̇)``; default the arm at rest at ``q = 0``.
    plant_config : ManipulatorConfig, optional
        The simulated arm (default: as printed).
    nominal : ManipulatorConfig, optional
        The controllers' model (default: the thesis's values; pass another for mismatch).

    Returns
    -------
    StudyResult
    """
    ref = SinusoidReference(offset=0.0, amplitude=1.0, omega=1.0, n=2)
    blf = SymmetricBLF(kb=SYM_KB, K1=K1, K2=K2, nominal=nominal)
    return _compare("manipulator-sym",
                    "2-DoF manipulator, q_d = sin t, symmetric bounds |z1| < 0.06 rad",
                    blf, ref, duration, physics_rate, x0, plant_config)


def asymmetric_study(duration: float = HORIZON, physics_rate: int = PHYSICS_RATE,
                     K1=DEFAULT_K1, K2=DEFAULT_K2, x0=None,
                     plant_config: ManipulatorConfig | None = None,
                     nominal: ManipulatorConfig | None = None) -> StudyResult:
    """Asymmetric-bound case: ``q_d = -0.02 + sin t``, ``-0.06 < z1 < 0.1 rad``, BLF vs PID.

    Parameters as for :func:`symmetric_study`.
    """
    ref = SinusoidReference(offset=ASYM_OFFSET, amplitude=1.0, omega=1.0, n=2)
    blf = AsymmetricBLF(ka=ASYM_KA, kb=ASYM_KB, K1=K1, K2=K2, nominal=nominal)
    return _compare("manipulator-asym",
                    "2-DoF manipulator, q_d = -0.02 + sin t, asymmetric bounds "
                    "-0.06 < z1 < 0.1 rad",
                    blf, ref, duration, physics_rate, x0, plant_config)


def gain_study(pairs: Sequence[tuple[float, float]] = DEFAULT_GAIN_PAIRS,
               duration: float = HORIZON, physics_rate: int = PHYSICS_RATE, x0=None,
               plant_config: ManipulatorConfig | None = None,
               nominal: ManipulatorConfig | None = None) -> StudyResult:
    """Asymmetric case with several ``(K1, K2)`` pairs, each BLF against its matched PID.

    Parameters
    ----------
    pairs : sequence of (K1, K2)
        Default :data:`DEFAULT_GAIN_PAIRS`.
    duration, physics_rate, x0, plant_config, nominal
        As for :func:`symmetric_study`.

    Returns
    -------
    StudyResult
        ``runs`` alternate BLF and matched PID per pair, labelled with the gains.
    """
    duration = _check_duration(duration, physics_rate)
    if not pairs or any(len(p) != 2 for p in pairs):
        raise ValueError(f"pairs must be a non-empty sequence of (K1, K2), got {pairs!r}")
    pairs = [(p[0], p[1]) for p in pairs]
    ref = SinusoidReference(offset=ASYM_OFFSET, amplitude=1.0, omega=1.0, n=2)
    plant = ManipulatorPlant(plant_config)
    x0, z0 = _initial(ref, x0)
    runs = []
    lo = hi = None
    for k1, k2 in pairs:
        blf = AsymmetricBLF(ka=ASYM_KA, kb=ASYM_KB, K1=k1, K2=k2, nominal=nominal)
        lo, hi = blf.error_bounds()
        pid = ComputedTorquePID.matched_to(blf)
        tag = f"K1={k1:g}, K2={k2:g}"
        runs.append(fly(plant, blf, ref, x0, duration, (lo, hi), physics_rate, f"BLF {tag}"))
        runs.append(fly(plant, pid, ref, x0, duration, (lo, hi), physics_rate,
                        f"PID matched to {tag}"))
    assert lo is not None and hi is not None  # pairs is not empty
    return StudyResult("manipulator-gains",
                       "asymmetric case, BLF for several (K1, K2) vs the PID matched to each",
                       lo, hi, x0, z0, duration, int(physics_rate), tuple(runs),
                       notes={"pairs": pairs, "plant": plant_config_dict(plant.config)})
