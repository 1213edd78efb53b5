"""``blfquad reproduce --crazyflie``: the BLF laws beside the Crazyflie firmware's own
controllers on a Crazyflie-scale mission (issue #25; ``docs/crazyflie.md``).

Not a claim of the thesis (its hardware was a 1.4 kg quadrotor on motion capture), but the way
onto a real vehicle: the chapter-3 RSB as compiled (``rsb``) and as the Crazyflie app flies it
(``rsb-c``, the C99 float32 law), both in the mission's designed reading, the geometric law on
the firmware's Lee gains, and, with a firmware tree (``CRAZYFLIE_FIRMWARE``), the firmware's
PID, Mellinger, Lee and Brescianini built from it, all on the same sampled runs of the
``crazyflie`` campaign (``campaigns/data/crazyflie.toml``: parcel mass, breeze, gust, start
errors, motion-capture noise) at the firmware's 1 kHz loop.  The comparison is
:func:`blfquad.thesis.baselines.run_comparison`'s; this module only says what it flies.
"""

from __future__ import annotations

from pathlib import Path

from ..adapters.crazyflie_firmware import NAMED, register_if_configured
from ..controllers.registry import QUADROTOR_CONTROLLERS
from .baselines import ComparisonResult, ComparisonSpec, run_comparison

#: The firmware's controllers (registered with a firmware tree: blfquad.adapters.crazyflie_firmware)
FIRMWARE = tuple(NAMED)
#: What is tuned: nothing.
TUNING = ("No gain was tuned for this comparison: rsb and rsb-c fly the crazyflie mission's "
          "designed reading (docs/design.md: chosen before flight from the vehicle, the rates "
          "and the stated ranges), geometric the firmware's Lee gains (per unit mass, x the "
          "vehicle's 31.9 g), and the firmware's controllers their firmware defaults.")


def crazyflie_spec(quick: bool) -> ComparisonSpec:
    """The comparison ``reproduce --crazyflie`` flies: 20 runs of the whole 20 s mission
    (``quick``: 2 runs of 4 s), the firmware's controllers included when they are registered."""
    register_if_configured()
    fw = tuple(n for n in FIRMWARE if n in QUADROTOR_CONTROLLERS)
    controllers = ("rsb", "rsb-c", "geometric", *fw)
    if quick:
        return ComparisonSpec(missions=("crazyflie",), controllers=controllers, runs=2,
                              rate=1000, horizon={"crazyflie": 4.0}, compute_steps=100,
                              chunk_size=2, vary={}, tuning=TUNING)
    return ComparisonSpec(missions=("crazyflie",), controllers=controllers, runs=20, rate=1000,
                          vary={}, tuning=TUNING)


def run_crazyflie(out: str | Path, quick: bool, executor=None,
                  progress: bool = True) -> ComparisonResult:
    """Fly (or resume) the Crazyflie comparison into ``out``."""
    return run_comparison(out, crazyflie_spec(quick), executor=executor, progress=progress)
