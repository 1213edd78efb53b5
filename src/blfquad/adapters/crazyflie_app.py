"""The Crazyflie out-of-tree app: blfquad's robust BLF law as firmware, written and checked here.

:func:`write_app` writes a folder a user drops into a Crazyflie firmware checkout
(``examples/``) and builds with the firmware's own ``make``: ``app-config`` (the app layer and
``CONFIG_CONTROLLER_OOT``), the Kbuild files, ``src/controller_blf.c`` (the firmware's
``controllerOutOfTree`` entry calling the law), the law itself (``blf_law.c``, ``blf_law.h``,
the generated ``blf_records.h``) and ``src/blf_gains.h``, the parameters of the law it was
written for (e.g. the mission's designed ``rsb``), which the firmware exposes as its ``blf``
parameter group.  ``docs/crazyflie.md`` gives the steps.

:class:`AppController` flies that app *through the firmware's entry point* inside blfquad's
engine: ``csrc/oot_host.c`` fills the firmware's ``state_t``, ``sensorData_t`` and
``setpoint_t`` from blfquad's records as the stabilizer hands them over, calls
``controllerOutOfTree`` at every 1 kHz tick, and reads ``control_t`` back; it is compiled on the
host against the firmware's headers (``UNIT_TEST_MODE``).  The firmware is GPL-3.0: nothing of
it is linked into blfquad or shipped; a firmware tree is used only when one is given.
"""

from __future__ import annotations

import ctypes
import functools
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numba import njit

from .. import layout as L
from .._cache import user_cache_dir
from ..atomic import atomic_write_text, make_folder
from ..controllers import c_law
from ..controllers.robust import ROBUST_PARAMS, RobustLaw
from .crazyflie_firmware import MAIN_LOOP_RATE, FirmwareError, firmware_tree

#: The app's files: path in the app folder -> source in ``csrc`` (``None``: generated).
APP_LAYOUT = {
    "app-config": "app/app-config",
    "Makefile": "app/Makefile",
    "Kbuild": "app/Kbuild",
    "src/Kbuild": "app/Kbuild.src",
    "src/app.c": "app/app.c",
    "src/controller_blf.c": "app/controller_blf.c",
    "src/blf_law.c": "blf_law.c",
    "src/blf_law.h": "blf_law.h",
    "src/blf_records.h": None,
    "src/blf_gains.h": None,
    "README.md": None,
}
#: The firmware's header folders the app includes (relative to the firmware tree; the list of
#: the firmware's own ``bindings/setup.py``, without the generated configuration).
FIRMWARE_INCLUDES = ("src/modules/interface", "src/modules/interface/controller",
                     "src/modules/interface/kalman_core", "src/modules/interface/outlierfilter",
                     "src/hal/interface", "src/utils/interface/lighthouse", "src/utils/interface",
                     "src/config", "src/drivers/interface", "src/platform/interface")
#: The control rate the app runs the law at (its ``BLF_RATE``: the firmware's main loop), Hz.
APP_RATE = MAIN_LOOP_RATE


class AppError(FirmwareError):
    """The app could not be written or built (the message says why; a missing or wrong
    firmware tree is the :class:`FirmwareError` it derives from)."""


def _c_float(x: float) -> str:
    """``x`` as a C float literal that rounds to the same float32."""
    v = float(np.float32(x))
    if not np.isfinite(v):
        raise AppError(f"parameter value {x!r} is not finite")
    text = f"{v:.9g}"
    return text + ("f" if any(c in text for c in ".en") else ".0f")


def gains_header(law: RobustLaw, provenance: str) -> str:
    """``blf_gains.h``: ``BLF_GAINS_INIT``, the designated initialiser of ``blf_params_t`` with
    ``law``'s parameters (:meth:`Controller.params`, in float32)."""
    cp = law.params()
    c_law.check_params(cp)
    lines = []
    for f in ROBUST_PARAMS.fields:
        if f.size == 1:
            lines.append(f"    .{f.name} = {_c_float(cp[ROBUST_PARAMS.offset(f.name)])},")
        else:
            vals = cp[ROBUST_PARAMS.slice(f.name)]
            if not np.any(vals):
                continue  # zero-initialised
            lines.append(f"    .{f.name} = {{{', '.join(_c_float(v) for v in vals)}}},")
    head = "\n".join(f" * {line}" for line in provenance.splitlines())
    return ("/* blf_gains.h - the parameters blfquad wrote this app with (blfquad crazyflie-app):\n"
            f"{head}\n */\n#ifndef BLF_GAINS_H\n#define BLF_GAINS_H\n\n"
            "#define BLF_GAINS_INIT { \\\n" + " \\\n".join(lines) + " \\\n}\n\n#endif\n")


def _readme(law: RobustLaw, provenance: str) -> str:
    return f"""# {law.name}: blfquad's robust BLF law as a Crazyflie out-of-tree controller

Written by `blfquad crazyflie-app`. {provenance}

The law is `src/blf_law.c` (C99, single precision, no heap); `src/controller_blf.c` is the
firmware's out-of-tree controller entry that feeds it the estimator's state, the gyro and the
commander's setpoint at 1 kHz and returns the wrench (`controlModeForceTorque`);
`src/blf_gains.h` holds the parameters above. blfquad flew this folder's law through
`controllerOutOfTree` on the host before writing it (see `docs/crazyflie.md` in blfquad).

## Build and flash

1. A firmware checkout with its submodules and the ARM toolchain (`arm-none-eabi-gcc`):
   `git clone --recursive https://github.com/bitcraze/crazyflie-firmware`.
2. Put this folder in `crazyflie-firmware/examples/` (or build from anywhere with
   `make CRAZYFLIE_BASE=/path/to/crazyflie-firmware`).
3. `make -j$(nproc)` here builds `build/cf2.bin`; `make cload` flashes it over a Crazyradio
   (the Crazyflie in bootloader mode), or `cfloader flash build/cf2.bin stm32-fw`.
4. Select the controller: parameter `stabilizer.controller` = the out-of-tree one (the last
   entry of the firmware's `ControllerType`, `ControllerTypeOot`).

## In flight

- Parameter group `blf`: bounds `kp_*` (m), `kq_*` (rad), gains `l1p_*`, `l2p_*`, `l1q_*`,
  `l2q_*`, `mass`, `eps_p`, `eps_q`, `E_p`, `E_q`; `blf.status` is 0 when the parameters are
  flown (else `blf_check_params`'s code: nothing is commanded). A change takes effect at once;
  the law's guarantees hold only for the designed values.
- Log group `blf`: the barriered errors `ex`, `ey`, `ez` (m), `eroll`, `epitch`, `eyaw` and the
  commanded thrust (N).
- The setpoint must be an absolute position (`modeAbs`, e.g. the high-level commander); with
  none (`mode.z` disabled) the app commands no thrust.

## Before flying

`--check` flew the mission as its file states its sensor. Real motion capture is noisy: state
its noise in the mission's `[sensor]` and run `blfquad design` on it, whose noise condition
says whether these gains tolerate it. On blfquad's crazyflie mission the designed rsb keeps its
bounds with 0.1 mm of position noise but not with 0.25 mm, where the noise saturates the rotors
(docs/crazyflie.md).

## What was not tested

The radio, the real estimator and its timing, the motors' real response, and flashing: blfquad
tests the law and this entry point on the host with the firmware's own headers and structs.
"""


def app_files(law: RobustLaw, provenance: str) -> dict[str, str]:
    """The app folder's files, path -> text (see :data:`APP_LAYOUT`)."""
    src = c_law.source_dir()
    out = {}
    for rel, source in APP_LAYOUT.items():
        if source is not None:
            out[rel] = (src / source).read_text(encoding="utf-8")
    out["src/blf_records.h"] = c_law.records_header()
    out["src/blf_gains.h"] = gains_header(law, provenance)
    out["README.md"] = _readme(law, provenance)
    return out


def write_app(out: Path, law: RobustLaw, provenance: str) -> list[Path]:
    """Write the app folder for ``law`` at ``out`` (created; an existing folder must be an app
    this function wrote, whose files it replaces); the paths written.

    Raises
    ------
    AppError
        ``out`` is a file, or a folder with other contents.
    """
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise AppError(f"{out} exists and is not a folder")
    if out.is_dir() and any(out.iterdir()) and not (out / "src" / "blf_gains.h").is_file():
        raise AppError(f"{out} is a folder with other contents, not a blfquad app: give a new "
                       f"or empty folder")
    written = []
    for rel, text in app_files(law, provenance).items():
        path = out / rel
        make_folder(path.parent)
        atomic_write_text(path, text)
        written.append(path)
    return written


def build_host_app(law: RobustLaw, provenance: str, tree: str | Path | None = None,
                   cache: Path | None = None) -> Path:
    """Compile the app for ``law`` with the firmware's headers (``UNIT_TEST_MODE``) and the host
    harness ``oot_host.c`` into a shared library; its path (cached by the sources' hash).

    Raises
    ------
    FirmwareError
        ``tree`` (or ``$CRAZYFLIE_FIRMWARE``) is not a firmware tree.
    CLawError
        No compiler, or the build failed.
    """
    fw = firmware_tree(tree)
    files = app_files(law, provenance)
    for name in ("oot_host.c", "blf_convert.h"):
        files[f"src/{name}"] = (c_law.source_dir() / name).read_text(encoding="utf-8")
    args = ["-Wno-unused-variable", "-Wno-unused-const-variable", "-DUNIT_TEST_MODE",
            "-DCONFIG_CONTROLLER_OOT", "-Isrc", *(f"-I{fw / d}" for d in FIRMWARE_INCLUDES)]
    return c_law.build_shared(files, ["src/controller_blf.c", "src/blf_law.c", "src/oot_host.c"],
                              args, cache or user_cache_dir().parent / "crazyflie_app",
                              "libblf_app.so")


@functools.cache
def _app_step(path: str):
    """The engine's controller step flying the host-built app at ``path`` (one per library;
    its statics are the app's: one flight at a time)."""
    lib = ctypes.CDLL(path)
    fn = lib.oot_host_step
    p = ctypes.c_void_p
    fn.argtypes = [ctypes.c_uint, p, p, p, p, ctypes.c_long]
    fn.restype = None

    @njit
    def step(t, y, r, cp, mem, u, e):
        fn(np.uint32(mem[0]), y.ctypes, r.ctypes, u.ctypes, e.ctypes, e.shape[0])
        mem[0] += 1.0  # the stabilizer's tick

    return step


class AppController:
    """Mixin: a robust law flown by the Crazyflie app written for it, through the firmware's
    ``controllerOutOfTree`` (:func:`build_host_app`); its gains, bounds and error layout are the
    law's, its arithmetic the app's.  The app keeps its state in statics, as on the vehicle, so
    a built app flies one flight at a time; the mission's control rate must be
    :data:`APP_RATE`."""

    app_library: Path

    def initial_memory(self) -> np.ndarray:
        return np.zeros(1)  # the tick

    @property
    def step_fn(self):
        return _app_step(str(self.app_library))


def app_controller(law: RobustLaw, provenance: str, tree: str | Path | None = None):
    """``law`` flown through its Crazyflie app (an instance of a subclass of ``type(law)`` and
    :class:`AppController`, named ``<law>-app``), the app built with the firmware at ``tree``."""
    lib = build_host_app(law, provenance, tree)
    cls = type(f"{type(law).__name__}App", (AppController, type(law)),
               {"name": f"{law.name.removesuffix('-c')}-app", "app_library": lib})
    return cls(law.gains)



@dataclass(frozen=True)
class AppCheck:
    """A mission flown by a law and by its Crazyflie app (:func:`check_app`).

    Attributes
    ----------
    mission, controller : str
    law_outcome, app_outcome : str
        How each flight ended (:class:`~blfquad.sim.result.Outcome` text).
    position_difference : float
        Largest distance between the two flights' positions, m.
    law_ratio, app_ratio : float
        Largest ``|e| / bound`` of each flight.
    flown_s : float
        How long the app's flight lasted, s.
    """

    mission: str
    controller: str
    law_outcome: str
    app_outcome: str
    position_difference: float
    law_ratio: float
    app_ratio: float
    flown_s: float


def check_app(mission, law: RobustLaw, provenance: str, tree: str | Path | None = None
              ) -> AppCheck:
    """Fly ``mission`` with ``law`` (compiled, float64) and with its app through
    ``controllerOutOfTree`` (float32, the firmware's structs); what they did.

    Raises
    ------
    AppError
        The mission's control rate is not the app's :data:`APP_RATE`, or the app does not build.
    """
    from ..sim.simulate import simulate
    from ..studies.flights import flight_kwargs

    rate = float(mission.spec.rates.control)
    if rate != APP_RATE:
        raise AppError(f"the app runs the law at the firmware's {APP_RATE:g} Hz main loop; the "
                       f"mission's control rate is {rate:g} Hz (set rates.control = "
                       f"{APP_RATE:g})")
    app = app_controller(law, provenance, tree)
    a = simulate(**flight_kwargs(mission, law))
    b = simulate(**flight_kwargs(mission, app))
    n = min(len(a.t), len(b.t))
    dp = (float(np.max(np.linalg.norm(a.x[:n, L.QX_POS] - b.x[:n, L.QX_POS], axis=1))) if n
          else 0.0)
    return AppCheck(str(mission.spec.name), law.name, str(a.outcome), str(b.outcome), dp,
                    float(np.max(a.peak_ratio)), float(np.max(b.peak_ratio)),
                    float(b.flown_span()))


def check_text(c: AppCheck) -> str:
    """What :func:`check_app` found, for the terminal."""
    return (f"{c.mission}, {c.controller}: compiled law (float64): {c.law_outcome}; largest "
            f"|e|/bound {c.law_ratio:.3f}\n"
            f"{c.mission}, {c.controller} through the app's controllerOutOfTree (float32): "
            f"{c.app_outcome}; largest |e|/bound {c.app_ratio:.3f}; positions within "
            f"{c.position_difference:.2e} m of the compiled law's")
