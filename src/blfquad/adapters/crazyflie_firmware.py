"""The Crazyflie firmware's own controllers (PID, Mellinger, Lee, Brescianini) as blfquad baselines.

The `crazyflie-firmware <https://github.com/bitcraze/crazyflie-firmware>`_ builds Python bindings
of its controllers (``make bindings_python``: the module ``cffirmware``, SWIG over the
firmware's C sources).  The firmware is GPL-3.0: blfquad links nothing of it and ships none of
it.  It is used only when a firmware tree is given (the ``CRAZYFLIE_FIRMWARE`` environment
variable or an argument): :func:`build_bindings` copies the tree into a cache folder keyed by
its content, builds the bindings there (never in the tree, which may be read-only) and imports
them; a cached build is reused.

:class:`FirmwareController` flies one of the firmware's controllers as a blfquad
:class:`~blfquad.controllers.base.PythonLevelController`.  At every control step it does what
the firmware's stabilizer loop (``src/modules/src/stabilizer.c``) does between the estimator
and the motors:

1. **The structs, filled as the firmware fills them.**  ``state_t`` as the Kalman estimator
   externalises it (``kalmanCoreExternalizeState``): position and velocity (world, m, m/s),
   ``attitudeQuaternion`` (x, y, z, w) and ``attitude`` (roll, pitch, yaw in degrees, ZYX,
   with the legacy CF2 inversion: ``attitude.pitch = -pitch``); ``sensorData_t.gyro`` the body
   rates in deg/s (not inverted: the controllers invert what they need).  ``setpoint_t`` as the
   high-level commander fills it from a trajectory evaluation (``crtp_commander_high_level.c``,
   ``pptraj.c`` ``poly4d_eval``): ``mode.x/y/z = modeAbs``, ``mode.yaw = modeAbs``,
   ``mode.roll/pitch/quat = modeDisable``, position, velocity, acceleration (m/s²), jerk
   (m/s³), ``attitude.yaw`` (deg) and ``attitudeRate`` (deg/s) the flat-output body rates from
   the jerk and the yaw rate.  Not measured by blfquad, hence fixed: ``sensorData_t.acc`` is
   the accelerometer at rest (``Rᵀ e3`` g) and ``state_t.acc`` zero — the four controllers only
   log them.
2. **The tick.**  The engine must call the controller at 1 kHz (the stabilizer's
   ``RATE_MAIN_LOOP``); the step counter ``round(t · 1000)`` is passed as ``stabilizerStep``, so
   the controllers' own ``RATE_DO_EXECUTE`` schedule their loops as on the vehicle: attitude at
   500 Hz (even ticks), position at 100 Hz (every 10th tick; Brescianini runs its whole law at
   100 Hz), the held ``control_t`` in between.
3. **The motors, through the firmware.**  ``powerDistribution`` (the bindings) turns
   ``control_t`` (legacy counts or force/torque) into per-motor thrusts, ``65535`` counts =
   ``THRUST_MAX``; the battery compensation of ``stabilizer.c``/``motors.c``
   (``motorsCompensateBatteryVoltage``, re-written here: it is not in the bindings) inverts the
   firmware's cubic thrust-of-motor-voltage curve at the low-passed battery voltage; the
   bindings' ``powerDistributionCap`` caps the PWM.  The motor's thrust is the firmware's own
   curve at that PWM (so the firmware's thrust model is taken as the truth; its capping and its
   zero below ``THRUST_MIN`` are what the vehicle gets), and each rotor's speed the one of the
   vehicle's thrust curve giving ``f`` (``QuadrotorConfig.rotor_speed_for_thrust``).  Motor
   ``Mk`` is matched to the vehicle's rotor by its quadrant and spin (M1 front-right, M2
   back-right, M3 back-left, M4 front-left; M1, M3 CCW), checked against the vehicle file.
4. **The command.**  ``command="wrench"`` (default) writes the wrench those motor thrusts
   produce, ``A f / k_f`` with the vehicle's allocation matrix ``A`` (which maps ``k_f ω²``,
   the thrust of a plain curve): the plant's default allocator inverts it back to the same
   rotor speeds, so every mission can fly these controllers
   unchanged.  ``command="rotor_speeds"`` writes the four speeds themselves (rad/s, the
   vehicle's rotor order), for the rotor-speed actuator
   (:class:`blfquad.envs.mission.RotorSpeedClip`, :func:`rotor_speed_actuator`).  The two fly
   the same flight while every motor's thrust is within the vehicle's rotor limits; beyond
   them the rotor-speed clip clips each rotor alone (the allocator's ``"clip"`` mode), while
   the vehicle's ``allocation`` decides the wrench path (``cf2x_L250``'s
   ``"attitude-priority"`` keeps roll/pitch and gives up thrust and yaw instead).

The gains are the firmware's defaults (whatever the given tree compiles in).  PID and
Brescianini keep their state in C globals: two flights of the same one cannot interleave in one
process (a flight that finds another one stepped the same globals since its last step stops
with an error naming it; run such flights one after another).

What the firmware's controllers do on blfquad's Crazyflie (``tests/test_crazyflie_firmware.py``
pins each; firmware commit 2a18fc2, ``cf2_defconfig``):

* **Their nominal mass is the firmware's** ``CF_MASS`` (0.029 kg; the identified ``cf2x_L250``
  weighs 0.0319 kg).  Lee and Brescianini have no height integrator, so they settle below the
  setpoint by ``(m - m̄) g / (m̄ k_z)``: 0.140 m (Lee, ``Kpos_P.z = 7``) and 0.088 m
  (Brescianini, ``1/tau_z² = 11.1``); PID and Mellinger integrate it out, slowly.
* **Brescianini turns its horizontal force with twice the heading**: its desired attitude is
  ``qqmul(pitch-roll, yaw)`` and the firmware's ``qqmul(q, p)`` composes as ``p ⊗ q`` (its own
  ``qvrot`` shows it, against the comment in ``math3d.h``).  Right at heading 0, wrong way at
  π/2: away from heading 0 it oscillates with a growing amplitude (a hover at heading 0.3 rad
  swings 0.38 rad in attitude after 6 s here).  Its attitude error is written for
  Hamilton's product (``q⁻¹ ⊗ q_d``, a body-frame error), which the firmware's reverses.
* **Brescianini returns NaN torques for some exactly level states** with no horizontal error:
  ``vnormalize`` scales by ``1/|v|``, so its desired thrust direction ``(0, 0, z)`` becomes
  ``z · (1/z) = 1 - 2⁻²⁴`` for some ``z`` (float32); ``acosf`` of that is 3.45e-4 rad, above
  its arc-minute test (2.9e-4 rad), and the rotation axis is then ``vnormalize`` of an exactly
  zero cross product.  About 9 % of random exactly level states; the motors get nothing until
  its next 100 Hz update.  A measurement with any
  noise does not meet it.  :attr:`FirmwareSession.nonfinite_steps` counts such steps.
* **PID starts a flight with the motors off until its position loop first runs** (tick 0 of a
  flight from t = 0 runs it) and ``controllerPidInit`` does not reset all of its statics; a
  session starts it as from boot through the firmware's own reset path (see
  :meth:`FirmwareSession._reset_pid_statics`).

Registering: :func:`register` adds ``cf-pid``, ``cf-mellinger``, ``cf-lee`` and
``cf-brescianini`` to :data:`blfquad.controllers.registry.QUADROTOR_CONTROLLERS` through
:func:`blfquad.controllers.registry.register` (a floor-2 function this floor-6 module calls:
the registry never imports it); nothing is built until a flight starts.
"""

from __future__ import annotations

import hashlib
import importlib
import json
import math
import os
import shutil
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np

from .. import layout as L
from .._cache import user_cache_dir
from ..controllers import registry
from ..controllers.base import MissionLike, PythonLevelController
from ..models.quadrotor import QuadrotorConfig, load_vehicle
from ..models.rotors import allocation_matrix

#: the environment variable naming a firmware tree
FIRMWARE_ENV = "CRAZYFLIE_FIRMWARE"
#: Hz, the stabilizer's main loop (``RATE_MAIN_LOOP``): the only control rate the adapter flies
MAIN_LOOP_RATE = 1000
#: what marks a folder as a crazyflie-firmware tree (relative paths)
TREE_MARKERS = ("Makefile", "bindings/cffirmware.i", "bindings/setup.py",
                "src/modules/src/controller/controller_pid.c",
                "src/modules/src/power_distribution_quadrotor.c")
#: folders of a tree left out of its identity and of the copy (build outputs, VCS)
_SKIP = {"build", ".git"}
#: the firmware's platform constants the adapter reads (from the built configuration)
PLATFORM_MACROS = ("THRUST_MAX", "THRUST_MIN", "VMOTOR2THRUST0", "VMOTOR2THRUST1",
                   "VMOTOR2THRUST2", "VMOTOR2THRUST3", "ARM_LENGTH", "THRUST2TORQUE", "CF_MASS")
_UINT16_MAX = 65535


class FirmwareError(RuntimeError):
    """A firmware tree that is missing, not a crazyflie-firmware tree, or does not build."""


def cache_root() -> Path:
    """``$XDG_CACHE_HOME/blfquad/crazyflie-firmware``: where the bindings are built."""
    return user_cache_dir().parent / "crazyflie-firmware"


def firmware_tree(tree: str | os.PathLike | None = None) -> Path:
    """The firmware tree ``tree``, else ``$CRAZYFLIE_FIRMWARE``, checked.

    Raises
    ------
    FirmwareError
        Naming the path: none given, missing, or not a crazyflie-firmware tree (which marker
        file of :data:`TREE_MARKERS` is absent).
    """
    if tree is None:
        tree = os.environ.get(FIRMWARE_ENV) or None
        if tree is None:
            raise FirmwareError(f"no Crazyflie firmware tree: pass one or set {FIRMWARE_ENV}=PATH "
                                f"(a crazyflie-firmware checkout)")
    path = Path(tree).expanduser()
    if not path.is_dir():
        raise FirmwareError(f"Crazyflie firmware tree {str(path)!r} does not exist or is not a "
                            f"folder")
    missing = [m for m in TREE_MARKERS if not (path / m).is_file()]
    if missing:
        raise FirmwareError(f"{str(path)!r} is not a crazyflie-firmware tree: it has no "
                            f"{', '.join(missing)}")
    return path.resolve()


def tree_identity(tree: Path) -> str:
    """SHA-256 (first 16 hex digits) of the tree's files: relative paths and contents, every
    file but those under ``build/`` and ``.git/``.  Two trees with the same sources share a
    build; any edit makes a new one."""
    h = hashlib.sha256()
    files = []
    for dirpath, dirnames, filenames in os.walk(tree):
        if Path(dirpath) == tree:
            dirnames[:] = [d for d in dirnames if d not in _SKIP]
        files += [Path(dirpath) / f for f in filenames]
    for f in sorted(files, key=lambda p: p.relative_to(tree).as_posix()):
        if f.is_symlink() and not f.exists():
            continue
        h.update(f.relative_to(tree).as_posix().encode() + b"\0")
        h.update(f.read_bytes())
        h.update(b"\0")
    return h.hexdigest()[:16]


@dataclass(frozen=True)
class FirmwareBuild:
    """A built copy of a firmware tree's Python bindings.

    Attributes
    ----------
    tree : Path
        The tree given.
    identity : str
        :func:`tree_identity` of it.
    folder : Path
        The cached copy (``<identity>-<python tag>``); the bindings are in
        ``folder / "build"``.
    build_seconds : float or None
        Wall time of the build, s (None: the cached build was used).
    platform : dict
        The firmware's platform constants of the built configuration
        (:data:`PLATFORM_MACROS`: N, m, kg; ``VMOTOR2THRUSTk`` in N/V^k).
    module : module
        The imported ``cffirmware``.
    """

    tree: Path
    identity: str
    folder: Path
    build_seconds: float | None
    platform: dict
    module: Any


_BUILDS: dict[str, FirmwareBuild] = {}
_BUILD_LOCK = threading.Lock()


def _built(folder: Path) -> bool:
    b = folder / "build"
    return ((b / "cffirmware.py").is_file() and any(b.glob("_cffirmware*.so"))
            and (folder / "platform.json").is_file())


def _run(cmd: list[str], cwd: Path, env: dict, what: str, tree: Path) -> None:
    proc = subprocess.run(cmd, cwd=cwd, env=env, stdout=subprocess.PIPE,
                          stderr=subprocess.STDOUT, text=True, errors="replace")
    if proc.returncode != 0:
        tail = "\n".join(proc.stdout.strip().splitlines()[-25:])
        raise FirmwareError(f"building the Crazyflie firmware's bindings from {str(tree)!r} failed "
                            f"at `{what}` (exit {proc.returncode}, in {cwd}); the end of its "
                            f"output:\n{tail}")


def _platform_constants(folder: Path, env: dict, tree: Path) -> dict:
    """The platform macros of the built configuration, read by the C preprocessor from the
    firmware's own ``platform_defaults.h`` with the build's ``autoconf.h``."""
    src = folder / "build" / "blfquad_platform.c"
    src.write_text('#include "autoconf.h"\n#include "platform_defaults.h"\n')
    inc = ["build/include/generated", "src/platform/interface", "src/config",
           "src/modules/interface", "src/utils/interface", "src/hal/interface",
           "src/drivers/interface"]
    cmd = [os.environ.get("CC", "gcc"), "-E", "-dM", "-DUNIT_TEST_MODE",
           *[f"-I{i}" for i in inc], str(src)]
    proc = subprocess.run(cmd, cwd=folder, env=env, capture_output=True, text=True)
    if proc.returncode != 0:
        raise FirmwareError(f"reading the platform constants of {str(tree)!r} failed "
                            f"({' '.join(cmd)}):\n{proc.stderr.strip()[-2000:]}")
    macros = {}
    for line in proc.stdout.splitlines():
        parts = line.split(None, 2)
        if len(parts) == 3 and parts[0] == "#define" and parts[1] in PLATFORM_MACROS:
            macros[parts[1]] = parts[2]
    out = {}
    for name in PLATFORM_MACROS:
        text = macros.get(name)
        try:
            out[name] = float(text.strip().strip("()").rstrip("fF")) if text else None
        except ValueError:
            out[name] = None  # an expression (e.g. CF_MASS from a Kconfig value)
    for name in PLATFORM_MACROS[:6]:
        if out[name] is None:
            raise FirmwareError(f"the firmware tree {str(tree)!r} does not define {name} for its "
                                f"configuration (src/platform/interface/platform_defaults_*.h): "
                                f"the adapter needs CONFIG_ENABLE_THRUST_BAT_COMPENSATED's thrust "
                                f"curve")
    return out


def build_bindings(tree: str | os.PathLike | None = None, cache: str | os.PathLike | None = None,
                   ) -> FirmwareBuild:
    """Build (or find built) the firmware's Python bindings and import ``cffirmware``.

    The tree is copied to ``cache / "<identity>-<python tag>"`` (default :func:`cache_root`;
    e.g. ``e0fe6ceed78f9243-cpython-311``), where
    ``make cf2_defconfig && make bindings_python`` runs with this interpreter
    (``PYTHON=sys.executable``); the copy is renamed into place only when the build succeeded,
    so an interrupted build is never taken for a cached one.  A cached build is reused without
    running ``make``.

    Parameters
    ----------
    tree : path, optional
        A crazyflie-firmware tree; default ``$CRAZYFLIE_FIRMWARE``.
    cache : path, optional
        The cache folder; default :func:`cache_root`.

    Returns
    -------
    FirmwareBuild

    Raises
    ------
    FirmwareError
        No tree, not a firmware tree, ``swig`` or ``make`` missing, the build failing (with the
        tail of make's output), or another firmware's bindings already imported in this process.
    """
    path = firmware_tree(tree)
    identity = tree_identity(path)
    with _BUILD_LOCK:
        if identity in _BUILDS:
            return _BUILDS[identity]
        root = (Path(cache) if cache is not None else cache_root()).expanduser().resolve()
        if root == path or path in root.parents:
            raise FirmwareError(f"the cache folder {str(root)!r} is inside the firmware tree "
                                f"{str(path)!r}: the build would copy itself")
        # the extension is built for this interpreter: one folder per tree and Python ABI
        folder = root / f"{identity}-{sys.implementation.cache_tag}"
        env = dict(os.environ)
        env["PATH"] = os.pathsep.join([str(Path(sys.executable).parent), env.get("PATH", "")])
        seconds = None
        if not _built(folder):
            for tool, hint in (("make", "install make"), ("swig", "pip install swig (or "
                                                             "pip install 'blfquad[crazyflie]')")):
                if shutil.which(tool, path=env["PATH"]) is None:
                    raise FirmwareError(f"building the Crazyflie firmware's bindings needs "
                                        f"`{tool}`: {hint}")
            root.mkdir(parents=True, exist_ok=True)
            work = Path(tempfile.mkdtemp(prefix=f"{folder.name}.partial-", dir=root))
            try:
                t0 = time.perf_counter()
                shutil.copytree(path, work, dirs_exist_ok=True,
                                ignore=lambda d, names: [n for n in names if n in _SKIP
                                                         and Path(d) == path])
                for d in work.rglob("*"):  # a read-only tree copies read-only
                    if d.is_dir():
                        d.chmod(d.stat().st_mode | 0o700)
                    else:
                        d.chmod(d.stat().st_mode | 0o600)
                py = f"PYTHON={sys.executable}"
                _run(["make", "cf2_defconfig", py], work, env, "make cf2_defconfig", path)
                _run(["make", "bindings_python", py], work, env, "make bindings_python", path)
                platform = _platform_constants(work, env, path)
                (work / "platform.json").write_text(json.dumps(platform, indent=1))
                seconds = time.perf_counter() - t0
                (work / "build_seconds.txt").write_text(f"{seconds:.1f}\n")
                try:
                    work.rename(folder)
                except OSError:  # another process finished the same build first
                    if not _built(folder):
                        raise
                    shutil.rmtree(work, ignore_errors=True)
            except BaseException:
                shutil.rmtree(work, ignore_errors=True)
                raise
        platform = json.loads((folder / "platform.json").read_text())
        module = _import(folder / "build", path)
        build = FirmwareBuild(path, identity, folder, seconds, platform, module)
        _BUILDS[identity] = build
        return build


def _import(build_dir: Path, tree: Path) -> ModuleType:
    loaded = sys.modules.get("cffirmware")
    if loaded is not None:
        where = Path(getattr(loaded, "__file__", "") or "").parent
        if where != build_dir:
            raise FirmwareError(f"another cffirmware ({where}) is already imported in this "
                                f"process; the bindings of {str(tree)!r} (in {build_dir}) "
                                f"cannot be imported beside it")
        return loaded
    sys.path.insert(0, str(build_dir))
    try:
        return importlib.import_module("cffirmware")
    except ImportError as err:
        raise FirmwareError(f"the bindings built from {str(tree)!r} in {build_dir} do not "
                            f"import: {err}") from err
    finally:
        sys.path.remove(str(build_dir))


# -------------------------------------------------------------------------------------------------
# the firmware's motor path: power distribution, battery compensation, cap, thrust
# -------------------------------------------------------------------------------------------------
#: the firmware's motors M1..M4: (sign of x, sign of y) of the hub (body FLU) and spin
#: (+1 CCW seen from above, blfquad's convention), from power_distribution_quadrotor.c's
#: force/torque mixing (M1 front-right, M2 back-right, M3 back-left, M4 front-left)
FIRMWARE_MOTORS = ((+1, -1, +1), (-1, -1, -1), (-1, +1, +1), (+1, +1, -1))


def motor_order(vehicle: QuadrotorConfig) -> np.ndarray:
    """``order[k]`` = the vehicle's rotor index of firmware motor ``M(k+1)``, shape (4,).

    Raises
    ------
    ValueError
        Naming the vehicle when its rotors are not the firmware's X layout: one rotor per
        quadrant, spinning as the firmware's mixing assumes.
    """
    pos = vehicle.rotor_positions()
    order = []
    for sx, sy, spin in FIRMWARE_MOTORS:
        hits = [i for i in range(4) if np.sign(pos[i, 0]) == sx and np.sign(pos[i, 1]) == sy]
        if len(hits) != 1 or vehicle.directions[hits[0]] != spin:
            raise ValueError(
                f"vehicle {vehicle.name!r} is not the Crazyflie's X layout as the firmware mixes "
                f"it (M1 front-right CCW, M2 back-right CW, M3 back-left CCW, M4 front-left CW): "
                f"layout {vehicle.layout!r}, directions {list(vehicle.directions)}")
        order.append(hits[0])
    return np.array(order)


@dataclass(frozen=True)
class ThrustModel:
    """The firmware's thrust curve and battery compensation (``motors.c``
    ``motorsCompensateBatteryVoltage``, ``platform_defaults_cf2.h``).

    Attributes
    ----------
    thrust_max : float
        N per motor at 65535 linear counts (``THRUST_MAX``).
    thrust_min : float
        N: a request below it gives PWM 0 (``THRUST_MIN``).
    coefficients : tuple of 4 float
        ``VMOTOR2THRUST0..3``: thrust (N) = Σ c_k V^k, V the motor voltage.
    """

    thrust_max: float
    thrust_min: float
    coefficients: tuple[float, float, float, float]

    @classmethod
    def of(cls, platform: dict) -> ThrustModel:
        return cls(platform["THRUST_MAX"], platform["THRUST_MIN"],
                   tuple(platform[f"VMOTOR2THRUST{k}"] for k in range(4)))  # type: ignore[arg-type]

    def compensate(self, counts: float, supply_voltage: float) -> float:
        """PWM (uncapped, float) that gives ``counts`` linear thrust counts at the battery
        voltage ``supply_voltage`` (V): the inverse cubic, as the firmware computes it."""
        if supply_voltage < 2.0:
            return 0.0
        thrust = counts / 65535.0 * self.thrust_max
        if thrust < self.thrust_min:
            return 0.0
        c0, c1, c2, c3 = self.coefficients
        p = -c2 / (3 * c3)
        q = p ** 3 + (c2 * c1 - 3 * c3 * (c0 - thrust)) / (6 * c3 * c3)
        r = c1 / (3 * c3)
        qrp = math.sqrt(q * q + (r - p * p) ** 3)
        v = math.cbrt(q + qrp) + math.cbrt(q - qrp) + p
        return _UINT16_MAX * v / supply_voltage

    def thrust(self, pwm: int, supply_voltage: float) -> float:
        """N, one motor's thrust at ``pwm`` (0..65535) and battery voltage ``supply_voltage``
        (V) by the same curve (0 at PWM 0)."""
        if pwm <= 0:
            return 0.0
        v = supply_voltage * pwm / 65535.0
        c0, c1, c2, c3 = self.coefficients
        return max(0.0, c0 + v * (c1 + v * (c2 + v * c3)))


def _int32(x: float) -> int:
    """C's float -> int32_t conversion (truncation toward zero) of the firmware's
    ``motorThrustBatCompUncapped->list[i] = <float>``."""
    return int(max(min(x, 2.0 ** 31 - 1), -(2.0 ** 31)))


# -------------------------------------------------------------------------------------------------
# the controller
# -------------------------------------------------------------------------------------------------
#: the firmware controllers flown, by short name: (registry name, description)
FIRMWARE_CONTROLLERS = {
    "pid": ("cf-pid", "the Crazyflie firmware's cascaded PID (controller_pid.c), its default "
                      "gains"),
    "mellinger": ("cf-mellinger", "the Crazyflie firmware's Mellinger controller "
                                  "(controller_mellinger.c), its default gains"),
    "lee": ("cf-lee", "the Crazyflie firmware's Lee geometric controller (controller_lee.c), its "
                      "default gains"),
    "brescianini": ("cf-brescianini", "the Crazyflie firmware's Brescianini controller "
                                      "(controller_brescianini.c), its default gains"),
}
COMMANDS = ("wrench", "rotor_speeds")
#: who last stepped each controller whose state is C globals (see the module docstring)
_GLOBAL_OWNER: dict[str, int] = {}


class FirmwareController(PythonLevelController):
    """One of the Crazyflie firmware's controllers flown through its bindings (module docstring).

    Parameters
    ----------
    kind : {"pid", "mellinger", "lee", "brescianini"}
    vehicle : QuadrotorConfig or str, default "cf2x_L250"
        The vehicle whose rotors the firmware's motors drive (its ``k_f``, rotor order, and
        allocation matrix for the wrench command).
    battery_voltage : float, default 3.7
        V, the battery the firmware measures (held; the firmware low-passes it from its 4.2 V
        start with its own filter, b = 0.01 per tick).  3.7 V: a LiPo at mid-charge.
    command : {"wrench", "rotor_speeds"}, default "wrench"
    firmware : path or FirmwareBuild, optional
        The firmware tree (default ``$CRAZYFLIE_FIRMWARE``) or a build; built on first use.
    """

    plant_kind = "quadrotor"
    command_level = "wrench"
    n_command = 4
    n_error = L.QE_N
    error_names = L.QE_NAMES

    def __init__(self, kind: str = "pid", vehicle: QuadrotorConfig | str = "cf2x_L250",
                 battery_voltage: float = 3.7, command: str = "wrench",
                 firmware: str | os.PathLike | FirmwareBuild | None = None):
        super().__init__()
        if kind not in FIRMWARE_CONTROLLERS:
            raise ValueError(f"FirmwareController.kind must be one of "
                             f"{list(FIRMWARE_CONTROLLERS)}, got {kind!r}")
        if command not in COMMANDS:
            raise ValueError(f"FirmwareController.command must be one of {list(COMMANDS)}, got "
                             f"{command!r}")
        try:
            v = float(battery_voltage)
        except (TypeError, ValueError):
            v = float("nan")
        if not 2.0 <= v <= 5.0:
            raise ValueError(f"FirmwareController.battery_voltage must be a number of volts in "
                             f"[2, 5] (a one-cell LiPo), got {battery_voltage!r}")
        self.kind = kind
        self.name = FIRMWARE_CONTROLLERS[kind][0]
        self.vehicle = load_vehicle(vehicle) if isinstance(vehicle, str) else vehicle
        self.order = motor_order(self.vehicle)
        self.battery_voltage = v
        self.command_level = command
        self._firmware = firmware
        self.last_session: FirmwareSession | None = None

    @classmethod
    def for_mission(cls, mission: MissionLike, gains) -> FirmwareController:
        """On the mission's vehicle; ``gains`` may set ``battery_voltage``, ``command`` and
        ``firmware`` (the controllers' gains are the firmware's)."""
        gains = dict(gains)
        gains.setdefault("vehicle", mission.vehicle)
        return cls(**gains)

    @property
    def build(self) -> FirmwareBuild:
        """The firmware's bindings (built on first use)."""
        if not isinstance(self._firmware, FirmwareBuild):
            self._firmware = build_bindings(self._firmware)
        return self._firmware

    def __getstate__(self) -> dict:
        """Pickled (e.g. for another process) with the tree, not the imported bindings."""
        state = self.__dict__.copy()
        if isinstance(state["_firmware"], FirmwareBuild):
            state["_firmware"] = state["_firmware"].tree
        state["last_session"] = None
        state["_door"] = state["_mem"] = None  # a fresh Python door (update) over there
        return state

    def python_session(self) -> Callable:
        """A fresh :class:`FirmwareSession` (also kept as :attr:`last_session`, to read its
        counters after a flight)."""
        self.last_session = FirmwareSession(self)
        return self.last_session


def _roll_pitch_yaw(qw, qx, qy, qz):
    """ZYX Euler angles (rad) of the quaternion, as ``kalmanCoreExternalizeState`` computes them."""
    yaw = math.atan2(2 * (qx * qy + qw * qz), qw * qw + qx * qx - qy * qy - qz * qz)
    pitch = math.asin(max(-1.0, min(1.0, -2 * (qx * qz - qw * qy))))
    roll = math.atan2(2 * (qy * qz + qw * qx), qw * qw - qx * qx - qy * qy + qz * qz)
    return roll, pitch, yaw


def flat_body_rates(acc, jerk, yaw, yaw_rate, gravity: float = 9.81) -> tuple[float, float, float]:
    """Body rates (rad/s) of the flat output, as the firmware's ``poly4d_eval`` computes the
    high-level commander's ``omega`` (``pptraj.c``; its ``GRAV`` = 9.81 m/s²): with the thrust
    direction ``z_b = (a + g e3)/|a + g e3|``, ``y_b ∝ z_b × (cos ψ, sin ψ, 0)``,
    ``x_b = y_b × z_b`` and ``h = (j - (j·z_b) z_b)/|a + g e3|``:
    ``(-h·y_b, h·x_b, z_b,z ψ̇)``.  Scalar arithmetic (it runs at every control step)."""
    tx, ty, tz = float(acc[0]), float(acc[1]), float(acc[2]) + gravity
    tn = math.sqrt(tx * tx + ty * ty + tz * tz)
    zx, zy, zz = tx / tn, ty / tn, tz / tn
    cx, cy = math.cos(yaw), math.sin(yaw)
    yx, yy, yz = -zz * cy, zz * cx, zx * cy - zy * cx  # z_b × (cx, cy, 0)
    yn = math.sqrt(yx * yx + yy * yy + yz * yz)
    yx, yy, yz = yx / yn, yy / yn, yz / yn
    xx, xy, xz = yy * zz - yz * zy, yz * zx - yx * zz, yx * zy - yy * zx  # y_b × z_b
    jx, jy, jz = float(jerk[0]), float(jerk[1]), float(jerk[2])
    jz_b = jx * zx + jy * zy + jz * zz
    hx, hy, hz = (jx - jz_b * zx) / tn, (jy - jz_b * zy) / tn, (jz - jz_b * zz) / tn
    return (-(hx * yx + hy * yy + hz * yz), hx * xx + hy * xy + hz * xz, zz * yaw_rate)


class FirmwareSession:
    """One flight of a :class:`FirmwareController`: its structs, the controller's state, the
    battery filter and the tick (see the module docstring).  ``step(t, y, r, u, e)``.

    Attributes
    ----------
    control : cffirmware.control_t
        The controller's last output (held between its loops' ticks, as in the firmware).
    pwm : ndarray, shape (4,)
        The last motor PWMs M1..M4 after the firmware's cap.
    capped_steps : int
        Steps at which ``powerDistributionCap`` capped the motors.
    nonfinite_steps : int
        Steps at which the controller's ``control_t`` held a NaN or infinity (passed on as the
        firmware passes it: ``powerDistribution``'s float-to-int conversion, then
        ``THRUST_MIN``'s zero).
    ticks : list of int
        The ``stabilizerStep`` of each call (for tests of the schedule).
    """

    def __init__(self, ctrl: FirmwareController):
        build = ctrl.build
        cf = self.cf = build.module
        self.ctrl = ctrl
        self.kind = ctrl.kind
        self.model = ThrustModel.of(build.platform)
        self.control = cf.control_t()
        self.setpoint = cf.setpoint_t()
        self.state = cf.state_t()
        self.sensors = cf.sensorData_t()
        self.uncapped = cf.motors_thrust_uncapped_t()
        self.compensated = cf.motors_thrust_uncapped_t()
        self.capped = cf.motors_thrust_pwm_t()
        self._ctx = None
        if self.kind == "mellinger":
            self._ctx = cf.controllerMellinger_t()
        elif self.kind == "lee":
            self._ctx = cf.controllerLee_t()
        self._fn = {"pid": cf.controllerPid, "mellinger": cf.controllerMellinger,
                    "lee": cf.controllerLee, "brescianini": cf.controllerBrescianini}[self.kind]
        self._started = False
        self.supply_voltage = 4.2  # the firmware's filter starts there (stabilizer.c)
        self.tick_prev: int | None = None
        self.ticks: list[int] = []
        self.pwm = np.zeros(4)
        self.capped_steps = 0
        self.nonfinite_steps = 0
        v = ctrl.vehicle
        self.vehicle = v
        self.kf = v.motor_constant
        self.A = allocation_matrix(v)
        self.order = ctrl.order
        self.gravity = v.gravity
        # the struct members, bound once (a SWIG member access makes a proxy each time)
        st, sp, se = self.state, self.setpoint, self.sensors
        self._st = (st.position, st.velocity, st.attitudeQuaternion, st.attitude)
        self._se = (se.gyro, se.acc)
        self._sp = (sp.position, sp.velocity, sp.acceleration, sp.jerk, sp.attitude,
                    sp.attitudeRate)
        m, mode = cf, sp.mode
        mode.x = mode.y = mode.z = m.modeAbs
        mode.roll = mode.pitch = mode.quat = m.modeDisable
        mode.yaw = m.modeAbs
        sp.velocity_body = False
        sp.thrust = 0.0
        self._motors = (self.uncapped.motors, self.compensated.motors, self.capped.motors)

    # --- the structs ----------------------------------------------------------------------------
    def fill(self, tick: int, y, r) -> None:
        """Fill ``state_t``, ``sensorData_t`` and ``setpoint_t`` from the measurement ``y`` and
        the reference ``r`` (blfquad layouts) as the firmware's estimator and high-level
        commander fill them (module docstring)."""
        y, r = np.asarray(y, float).tolist(), np.asarray(r, float).tolist()
        pos, vel, quat, att = self._st
        pos.x, pos.y, pos.z = y[L.QX_P0], y[L.QX_P0 + 1], y[L.QX_P0 + 2]
        vel.x, vel.y, vel.z = y[L.QX_V0], y[L.QX_V0 + 1], y[L.QX_V0 + 2]
        qw, qx, qy, qz = y[L.QX_Q0:L.QX_Q0 + 4]
        n = math.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
        qw, qx, qy, qz = qw / n, qx / n, qy / n, qz / n
        quat.x, quat.y, quat.z, quat.w = qx, qy, qz, qw
        roll, pitch, yaw = _roll_pitch_yaw(qw, qx, qy, qz)
        att.roll, att.pitch, att.yaw = math.degrees(roll), -math.degrees(pitch), math.degrees(yaw)
        gyro, acc = self._se
        gyro.x, gyro.y, gyro.z = (math.degrees(w) for w in y[L.QX_W0:L.QX_W0 + 3])
        # the accelerometer at rest, Rᵀ e3 in g (third row of R): logged only by the controllers
        acc.x = 2 * (qx * qz - qw * qy)
        acc.y = 2 * (qy * qz + qw * qx)
        acc.z = qw * qw - qx * qx - qy * qy + qz * qz
        sp_pos, sp_vel, sp_acc, sp_jerk, sp_att, sp_rate = self._sp
        self.setpoint.timestamp = tick
        sp_pos.x, sp_pos.y, sp_pos.z = r[L.QR_P0:L.QR_P0 + 3]
        sp_vel.x, sp_vel.y, sp_vel.z = r[L.QR_V0:L.QR_V0 + 3]
        acc_d, jerk_d = r[L.QR_A0:L.QR_A0 + 3], r[L.QR_J0:L.QR_J0 + 3]
        sp_acc.x, sp_acc.y, sp_acc.z = acc_d
        sp_jerk.x, sp_jerk.y, sp_jerk.z = jerk_d
        yaw_d = r[L.QR_YAW]
        sp_att.roll = sp_att.pitch = 0.0
        sp_att.yaw = math.degrees(yaw_d)
        w = flat_body_rates(acc_d, jerk_d, yaw_d, r[L.QR_YAW_RATE])
        sp_rate.roll, sp_rate.pitch, sp_rate.yaw = (math.degrees(x) for x in w)

    def run_controller(self, tick: int) -> None:
        """One call of the firmware controller at ``stabilizerStep = tick`` (init at the first)."""
        cf = self.cf
        if self.kind in ("pid", "brescianini"):
            owner = _GLOBAL_OWNER.get(self.kind)
            if self._started and owner != id(self):
                raise RuntimeError(
                    f"cffirmware's {self.kind} controller keeps its state in C globals and another "
                    f"flight of it stepped since this one's last step: fly {self.ctrl.name} "
                    f"flights one after another, not interleaved (simulate_many(..., "
                    f"workers=1))")
            _GLOBAL_OWNER[self.kind] = id(self)
        if not self._started:
            if self.kind == "pid":
                cf.controllerPidInit()
                self._reset_pid_statics()
            elif self.kind == "brescianini":
                cf.controllerBrescianiniInit()
            elif self.kind == "mellinger":
                cf.controllerMellingerInit(self._ctx)
            else:
                cf.controllerLeeInit(self._ctx)
            self._started = True
        if self._ctx is None:
            self._fn(self.control, self.setpoint, self.sensors, self.state, tick)
        else:
            self._fn(self._ctx, self.control, self.setpoint, self.sensors, self.state, tick)

    def _reset_pid_statics(self) -> None:
        """Start the PID as from boot.  ``controllerPidInit`` re-inits its PID objects but not
        the statics of ``controller_pid.c`` (the setpoint-mode memory, the held thrust and
        desired attitude) nor the position filters, which a previous flight in this process
        left behind.  The firmware's own reset path clears them: one call at an even tick that
        is no position tick (2: the attitude block runs, the position loop does not) with the
        motors off (``mode.z = modeDisable``, thrust 0) ends in ``controllerPidReinitialize``
        at the flight's first state; the flight's first real call then changes the setpoint
        mode back, which reinitialises once more."""
        cf, mode = self.cf, self.setpoint.mode
        saved = (mode.x, mode.y, mode.z)
        mode.x = mode.y = mode.z = cf.modeDisable
        cf.controllerPid(self.control, self.setpoint, self.sensors, self.state, 2)
        mode.x, mode.y, mode.z = saved

    def motors(self) -> np.ndarray:
        """The firmware's motor path on ``self.control``: per-motor thrust (N) of M1..M4,
        shape (4,); sets :attr:`pwm` (stabilizer.c ``controlMotors``)."""
        cf = self.cf
        un, comp, cap = self._motors
        c = self.control
        values: tuple[float, ...]
        if c.controlMode == cf.controlModeForceTorque:
            values = (c.thrustSi, c.torqueX, c.torqueY, c.torqueZ)
        else:  # legacy: int16 roll, pitch, yaw and a float thrust (counts)
            values = (c.thrust,)
        if not all(map(math.isfinite, values)):
            self.nonfinite_steps += 1
        cf.powerDistribution(self.control, self.uncapped)
        self.supply_voltage += 0.01 * (self.ctrl.battery_voltage - self.supply_voltage)
        vs = self.supply_voltage
        comp.m1 = _int32(self.model.compensate(un.m1, vs))
        comp.m2 = _int32(self.model.compensate(un.m2, vs))
        comp.m3 = _int32(self.model.compensate(un.m3, vs))
        comp.m4 = _int32(self.model.compensate(un.m4, vs))
        if cf.powerDistributionCap(self.compensated, self.capped):
            self.capped_steps += 1
        pwm = self.pwm
        pwm[0], pwm[1], pwm[2], pwm[3] = cap.m1, cap.m2, cap.m3, cap.m4
        return np.array([self.model.thrust(int(p), vs) for p in pwm])

    def rotor_thrusts(self, thrust_m) -> np.ndarray:
        """Motor thrusts ``thrust_m`` (M1..M4, N) in the vehicle's rotor order, none negative."""
        f = np.empty(4)
        f[self.order] = np.maximum(thrust_m, 0.0)
        return f

    def tick_of(self, t: float) -> int:
        """``stabilizerStep`` of time ``t`` (s): ``round(t · 1000)``; refuses any other rate."""
        k = round(t * MAIN_LOOP_RATE)
        if abs(t * MAIN_LOOP_RATE - k) > 1e-6 * max(1.0, abs(k)) or k < 0:
            raise ValueError(f"{self.ctrl.name} runs at the firmware's {MAIN_LOOP_RATE} Hz main "
                             f"loop: t = {t!r} s is not on its 1 ms grid")
        if self.tick_prev is not None and k != self.tick_prev + 1:
            raise ValueError(
                f"{self.ctrl.name} runs at the firmware's {MAIN_LOOP_RATE} Hz main loop (the "
                f"controllers schedule their loops on the step counter): it was called at "
                f"t = {self.tick_prev / MAIN_LOOP_RATE:g} s then t = {t:g} s; fly it with "
                f"control_rate={MAIN_LOOP_RATE}")
        self.tick_prev = k
        return k

    def __call__(self, t, y, r, u, e):
        tick = self.tick_of(float(t))
        self.ticks.append(tick)
        self.fill(tick, y, r)
        self.run_controller(tick)
        f = self.rotor_thrusts(self.motors())
        if self.ctrl.command_level == "rotor_speeds":  # the speeds of the vehicle's thrust curve
            u[:] = np.maximum(self.vehicle.rotor_speed_for_thrust(f), 0.0)
        else:  # the wrench of those thrusts: A maps k_f w², i.e. thrust / k_f per rotor
            u[:] = self.A @ (f / self.kf)
        for i in range(3):
            e[L.QE_POS.start + i] = y[L.QX_P0 + i] - r[L.QR_P0 + i]
        q = [float(y[L.QX_Q0 + i]) for i in range(4)]
        roll, pitch, yaw = _roll_pitch_yaw(*(x / math.sqrt(sum(v * v for v in q)) for x in q))
        e[L.QE_ATT0] = roll
        e[L.QE_ATT0 + 1] = pitch
        e[L.QE_ATT0 + 2] = math.remainder(yaw - float(r[L.QR_YAW]), 2 * math.pi)


def rotor_speed_actuator(vehicle: QuadrotorConfig):
    """The actuator a ``command="rotor_speeds"`` flight needs: the rotor-speed clip of the
    Gymnasium env's rotor-speed action (:class:`blfquad.envs.mission.RotorSpeedClip`)."""
    from ..envs.mission import RotorSpeedClip

    return RotorSpeedClip(vehicle)


class _FirmwareNamed(FirmwareController):
    """A :class:`FirmwareController` of one ``kind``: what the registry's names build."""

    kind_flown = "pid"

    def __init__(self, **keywords):
        if "kind" in keywords:
            raise TypeError(f"{type(self).__name__} flies the firmware's {self.kind_flown} "
                            f"controller: it takes no kind (got {keywords['kind']!r})")
        super().__init__(kind=self.kind_flown, **keywords)


class FirmwarePid(_FirmwareNamed):
    """The firmware's cascaded PID (``cf-pid``): :class:`FirmwareController` ``kind="pid"``."""

    name = "cf-pid"
    kind_flown = "pid"


class FirmwareMellinger(_FirmwareNamed):
    """The firmware's Mellinger controller (``cf-mellinger``)."""

    name = "cf-mellinger"
    kind_flown = "mellinger"


class FirmwareLee(_FirmwareNamed):
    """The firmware's Lee geometric controller (``cf-lee``)."""

    name = "cf-lee"
    kind_flown = "lee"


class FirmwareBrescianini(_FirmwareNamed):
    """The firmware's Brescianini controller (``cf-brescianini``)."""

    name = "cf-brescianini"
    kind_flown = "brescianini"


#: the registry's names of the four, with their classes
NAMED = {"cf-pid": FirmwarePid, "cf-mellinger": FirmwareMellinger, "cf-lee": FirmwareLee,
         "cf-brescianini": FirmwareBrescianini}



def register() -> None:
    """Add ``cf-pid``, ``cf-mellinger``, ``cf-lee`` and ``cf-brescianini`` to
    :data:`blfquad.controllers.registry.QUADROTOR_CONTROLLERS`, so that missions, campaigns and
    the command line can name them (idempotent; nothing is built until a flight starts).

    Explicit rather than at import: the registry is the floor-2 table every mission checks its
    names against, and code that walks it (building every registered controller for a mission)
    should see the firmware's controllers only when asked for, since flying them needs a
    firmware tree."""
    for cls in NAMED.values():
        registry.register(cls.name, cls, FIRMWARE_CONTROLLERS[cls.kind_flown][1])


def register_if_configured() -> bool:
    """:func:`register` when a firmware tree is configured (``$CRAZYFLIE_FIRMWARE`` is set):
    what the command line calls at start, and a campaign where it names a ``cf-`` controller
    (its check and each worker), so that a user who has pointed blfquad at a firmware can name
    ``cf-pid`` and the others anywhere.  Whether it registered."""
    if not os.environ.get("CRAZYFLIE_FIRMWARE"):
        return False
    register()
    return True
