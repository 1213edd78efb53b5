"""Batch throughput: RotorPy's batched (torch) simulator and ours, same vehicle, circle and rates.

Both fly ``B`` copies of RotorPy's AscTec Hummingbird (``rotorpy.vehicles.hummingbird_params``;
ours converted by :func:`blfquad.adapters.rotorpy.convert_params`, each plant with its own
aerodynamics, or none with ``--no-aero``) around the circle of ``bench_rotorpy.py`` (1 m radius,
0.2 Hz, 1 m height), each vehicle starting on it (differential flatness,
:func:`~blfquad.adapters.rotorpy.state_from_flat`) displaced by a seeded offset of up to 5 cm per
axis, the same offsets on both sides:

* RotorPy 3.0: ``rotorpy.simulate.simulate_batch`` with ``BatchedSE3Control`` (its default
  gains) on ``BatchedMultirotor(integrator="rk4")`` at ``t_step = 0.01`` s (its 100 Hz: one
  physics step per control step), ``BatchedThreeDCircularTraj`` (read at the vehicles' shared
  time, :class:`_SharedClock`: as shipped it raises on the time array ``simulate_batch``
  passes), ``BatchedNoWind``, ``check_collisions=False``, ``terminate=False``; it records every
  step (100 Hz).  Torch keeps its default thread count (printed) unless ``--torch-threads``
  says otherwise: on a loaded machine its two threads wait for each other (measured here with
  its fastest variant below at B = 1000, under a load of ~3 on 2 cores: 69-250 ms CPU per 10 ms
  step with 2 threads, a steady 17 ms with 1), so ``--torch-threads 1`` is the stable peer
  there.  Three variants, all flying the same paths:

  - *as shipped*: with its default ``BatchedImu``, as its ``examples/batched_simulation.py``
    does.  The IMU cannot be switched off: each step ``simulate_batch`` evaluates the dynamics
    once more for it (``statedot``) and calls it twice (noisy and ideal);
  - *idxs as tensors*: the same, with the indices of the running vehicles handed to the
    vehicle, controller and IMU as a torch tensor instead of a numpy array
    (:class:`_TensorIdxs`).  It matters with torch's two threads on a loaded machine (one
    index of a (1000, 3, 3) tensor by 1000 numpy indices measured 590 us CPU there, by a
    tensor 165 us; with one thread 13.5 and 10.5 us);
  - *idxs as tensors, no IMU*: also the IMU and its ``statedot`` replaced by zeros
    (:class:`_ZeroImu`, :class:`_NoStatedot`): the least its loop can do.

  The ratios are given against RotorPy as shipped (what issue #14 names) and, in brackets,
  against its fastest variant.
* blfquad: :func:`blfquad.simulate_batch` (one call of the compiled batch kernel, ``prange``
  over vehicles) with our geometric SE(3) controller (Lee et al. 2010, the law of
  ``SE3Control``, with the gains mapped as in ``bench_rotorpy.py``: ``k_x = m·kp_pos``,
  ``k_v = m·kd_pos``, ``k_R = J·kp_att``, ``k_Ω = J·kd_att``), control at 100 Hz, recording at
  100 Hz, RK4 physics at (a) 100 Hz, RotorPy's step, and (b) 1 kHz, our default.

For each it prints wall time, process CPU time (all threads), vehicle-simulated-seconds per wall
second and per CPU second, the ratios ours / RotorPy for (a) and (b), and, as the check that
all fly the same circle, each batch's RMS position error over all vehicles and samples and its
RMS distance to RotorPy's positions at the same times (they differ by the aerodynamic terms
our plant lacks, ``docs/rotorpy.md``).  ``--repeat N`` keeps each batch's best of N times.

The two sides run in separate processes, ours first in a fresh (spawned) one that never loads
torch: torch's OpenMP runtime and Numba's ("omp" threading layer) in one process slow each
other (measured at B = 1000: a torch run right after one of our batch calls took 22 s wall
instead of 3.4 s, and the next one twice its CPU time).  Warm-up is excluded on both sides:
each simulator first flies the same ``B`` vehicles for 0.05 s untimed (torch's first-call
allocations, our Numba cache load or compile), and the timed runs build their inputs
(initial-state tensors, RotorPy's ``BatchedMultirotorParams``, our run list) outside the timer;
both timers include the simulator's own per-call set-up (ours: ``simulate_batch`` preparing
each run in Python, ~0.3 s for 1000 runs, which short flights do not amortise) and the
stacking of its recording.

Needs torch and RotorPy's batched parts, which blfquad never requires; without them the script
says how to install them and exits 0.

Usage: ``python bench/bench_rotorpy_batch.py [--vehicles 1000] [--duration 10] [--repeat 1]
[--torch-threads N] [--no-aero]``
"""

from __future__ import annotations

import argparse
import importlib.util
import multiprocessing
import os
import sys

import numpy as np

sys.path.insert(0, os.path.dirname(__file__))
from bench_batch import _timed  # noqa: E402

#: How to make a peer environment (outside the project: blfquad never needs torch).
INSTALL = ("python -m venv /tmp/rpvenv && /tmp/rpvenv/bin/pip install torch --index-url "
           "https://download.pytorch.org/whl/cpu && /tmp/rpvenv/bin/pip install "
           "'rotorpy[batched]==3.0.0' -e .  # then run this script with /tmp/rpvenv/bin/python")

RATE = 100  # Hz: RotorPy's step, both controllers' rate and both recordings
FREQ = 0.2  # Hz, circle (bench_rotorpy.py's)
CENTER = (0.0, 0.0, 1.0)  # m
RADIUS = 1.0  # m
OFFSET = 0.05  # m, largest initial position offset per axis
WARMUP = 0.05  # s of untimed flight on each side


def missing_peer() -> str | None:
    """Why RotorPy's batched simulator cannot run here (None if it can)."""
    for mod in ("torch", "rotorpy", "torchdiffeq", "roma"):
        if importlib.util.find_spec(mod) is None:
            return f"{mod} is not importable"
    try:
        from rotorpy.simulate import simulate_batch  # noqa: F401
        from rotorpy.vehicles.multirotor import BatchedMultirotor  # noqa: F401
    except ImportError as err:  # an older RotorPy, or a broken torch
        return f"RotorPy's batched simulator does not import ({err})"
    return None


def initial_states(B: int, params: dict) -> list[dict]:
    """``B`` RotorPy state dicts (numpy) on the circle at t = 0, positions offset by a seeded
    uniform draw of at most :data:`OFFSET` m per axis."""
    from rotorpy.trajectories.circular_traj import ThreeDCircularTraj

    from blfquad.adapters.rotorpy import state_from_flat

    traj = ThreeDCircularTraj(center=np.array(CENTER), radius=np.array([RADIUS, RADIUS, 0.0]),
                              freq=np.array([FREQ, FREQ, 0.0]))
    s0 = state_from_flat(traj.update(0.0), params)
    rng = np.random.default_rng(0)
    out = []
    for d in rng.uniform(-OFFSET, OFFSET, (B, 3)):
        s = {k: np.array(v, float) for k, v in s0.items()}
        s["x"] = s["x"] + d
        out.append(s)
    return out


class _ZeroImu:
    """An IMU that measures nothing (zeros), for timing ``simulate_batch`` without its IMU."""

    def __init__(self, B: int):
        import torch

        self.zeros = torch.zeros(B, 3, dtype=torch.double)

    def measurement(self, state, acceleration, idxs=None, with_noise=True):
        return {"accel": self.zeros, "gyro": self.zeros}


class _NoStatedot:
    """A ``BatchedMultirotor`` whose ``statedot`` (the extra dynamics evaluation per step that
    only the IMU reads) returns zeros; ``step`` and everything else are the vehicle's own."""

    def __init__(self, vehicle):
        import torch

        self.vehicle = vehicle
        z = torch.zeros(vehicle.num_drones, 3, dtype=torch.double)
        self.zeros = {"vdot": z, "wdot": z}

    def __getattr__(self, name):
        return getattr(self.vehicle, name)

    def statedot(self, state, control, t_step, idxs):
        return self.zeros


class _TensorIdxs:
    """One of ``simulate_batch``'s parts (vehicle, controller, IMU) receiving the indices of the
    running vehicles as a torch tensor instead of the numpy array the loop passes.  The
    values, hence the results, are the same; only the peer's cost changes."""

    def __init__(self, part, methods: tuple[str, ...]):
        self.part, self.methods = part, methods

    def __getattr__(self, name):
        fn = getattr(self.part, name)
        if name not in self.methods:
            return fn
        import torch

        def call(*args, **kw):
            args = tuple(torch.from_numpy(a) if isinstance(a, np.ndarray) and a.dtype.kind == "i"
                         else a for a in args)
            if isinstance(kw.get("idxs"), np.ndarray):
                kw["idxs"] = torch.from_numpy(kw["idxs"])
            return fn(*args, **kw)

        return call


class _SharedClock:
    """RotorPy 3.0's ``BatchedThreeDCircularTraj`` called at one time: ``simulate_batch`` passes
    an array of the ``B`` vehicles' times, on which its yaw term (numpy array times a torch
    tensor) raises ``TypeError``; all vehicles here start at 0 and step together, so the first
    time is every vehicle's time."""

    def __init__(self, trajectories):
        self.trajectories = trajectories

    def update(self, t):
        return self.trajectories.update(float(np.asarray(t).flat[0]))


#: RotorPy variants timed: label -> (IMU and statedot as shipped, indices as tensors)
VARIANTS = {
    "as shipped": (True, False),
    "idxs as tensors": (True, True),
    "idxs as tensors, no IMU": (False, True),  # IMU and its statedot stubbed
}


def rotorpy_batch(states: list[dict], params: dict, duration: float, aero: bool,
                  sensing: bool = True, tensor_idxs: bool = False) -> dict:
    """Time one RotorPy ``simulate_batch`` of the vehicles ``states`` for ``duration`` s.

    Parameters
    ----------
    states : list of dict
        RotorPy initial states (numpy), one per vehicle.
    params : dict
        RotorPy vehicle dictionary.
    duration : float
        s of flight.
    aero : bool
        RotorPy's aerodynamics on (its default) or off.
    sensing : bool, default True
        Its ``BatchedImu`` (default parameters) and the vehicle's ``statedot`` as shipped, or
        both replaced by zeros (:class:`_ZeroImu`, :class:`_NoStatedot`).
    tensor_idxs : bool, default False
        Hand its parts the running vehicles' indices as a tensor (:class:`_TensorIdxs`).

    Returns
    -------
    dict
        ``wall``, ``cpu`` (s), ``rms`` (m, position error over all vehicles and samples),
        ``exits`` (set of exit-status names), ``t`` (N,) s and ``pos`` (B, N, 3) m recorded.
    """
    import torch
    from rotorpy.controllers.quadrotor_control import BatchedSE3Control
    from rotorpy.sensors.imu import BatchedImu
    from rotorpy.simulate import simulate_batch
    from rotorpy.trajectories.circular_traj import BatchedThreeDCircularTraj
    from rotorpy.vehicles.multirotor import BatchedMultirotor, BatchedMultirotorParams
    from rotorpy.wind.default_winds import BatchedNoWind
    from rotorpy.world import World

    B, dev = len(states), torch.device("cpu")
    x0 = {k: torch.tensor(np.stack([s[k] for s in states]), dtype=torch.double)
          for k in states[0]}
    bp = BatchedMultirotorParams([params] * B, B, dev)
    vehicle = BatchedMultirotor(bp, B, x0, dev, control_abstraction="cmd_motor_speeds",
                                aero=aero, integrator="rk4")
    controller = BatchedSE3Control(bp, B, dev)
    trajs = _SharedClock(BatchedThreeDCircularTraj(
        [list(CENTER)] * B, [[RADIUS, RADIUS, 0.0]] * B, [[FREQ, FREQ, 0.0]] * B, [False] * B,
        device=dev))
    sensor = BatchedImu(B, sampling_rate=RATE, device=dev) if sensing else _ZeroImu(B)
    if not sensing:
        vehicle = _NoStatedot(vehicle)
    if tensor_idxs:
        vehicle = _TensorIdxs(vehicle, ("step", "statedot"))
        controller = _TensorIdxs(controller, ("update",))
        sensor = _TensorIdxs(sensor, ("measurement",))
    world = World.empty((-10, 10, -10, 10, -10, 10))
    torch.manual_seed(0)  # its IMU noise
    out, cpu, wall = _timed(lambda: simulate_batch(
        world, x0, vehicle, controller, trajs, BatchedNoWind(B), sensor, np.full(B, duration),
        1.0 / RATE, 0.25, terminate=False, check_collisions=False))
    e = out[1]["x"] - out[3]["x"]  # (N, B, 3)
    return dict(wall=wall, cpu=cpu, rms=float(np.sqrt(np.mean(np.sum(e ** 2, axis=-1)))),
                exits={s.name for s in out[6]}, t=np.asarray(out[0])[:, 0],
                pos=out[1]["x"].transpose(1, 0, 2))


def our_runs(states: list[dict], params: dict, duration: float, aero: bool,
             physics_rate: int) -> list[dict]:
    """Our :func:`blfquad.simulate_batch` run list for the same vehicles, circle and gains."""
    from blfquad import CircleReference, QuadrotorPlant
    from blfquad.adapters.rotorpy import convert_params, geometric_like_se3control, state_to_x

    conv = convert_params(params, aero=aero)
    ctrl = geometric_like_se3control(params, conv)  # SE3Control's gains in our units
    plant = QuadrotorPlant(conv.config)
    ref = CircleReference(center=CENTER, radius=RADIUS, angular_rate=2 * np.pi * FREQ)
    return [dict(plant=plant, controller=ctrl, reference=ref, x0=state_to_x(s, conv),
                 duration=duration, physics_rate=physics_rate, control_rate=RATE,
                 record_rate=RATE) for s in states]


def ours_batch(runs: list[dict]) -> dict:
    """Time one :func:`blfquad.simulate_batch` of ``runs``; same keys as :func:`rotorpy_batch`."""
    from blfquad import simulate_batch

    res, cpu, wall = _timed(lambda: simulate_batch(runs))
    e = res.e[:, :, :3]  # (B, N, 3) position error
    return dict(wall=wall, cpu=cpu, rms=float(np.sqrt(np.nanmean(np.sum(e ** 2, axis=-1)))),
                exits={o.kind.name for o in res.outcomes}, ok=all(o.ok for o in res.outcomes),
                t=res.t, pos=res.x[:, :, :3])


def path_gap(a: dict, b: dict) -> float:
    """RMS distance (m) between two batches' positions at their common sample times, over all
    vehicles; raises if the samples are not at the same times."""
    n = min(len(a["t"]), len(b["t"]))
    if not np.allclose(a["t"][:n], b["t"][:n], atol=1e-9):
        raise RuntimeError("the two recordings are not sampled at the same times")
    d = a["pos"][:, :n] - b["pos"][:, :n]
    return float(np.sqrt(np.mean(np.sum(d ** 2, axis=-1))))


def best_of(fly, repeat: int) -> dict:
    """``fly()``'s result with its best wall and best CPU time of ``repeat`` calls (``worst``:
    the largest CPU time), the same rule on both sides."""
    runs = [fly() for _ in range(repeat)]
    return dict(runs[0], wall=min(r["wall"] for r in runs), cpu=min(r["cpu"] for r in runs),
                worst=max(r["cpu"] for r in runs))


def our_side(states: list[dict], params: dict, duration: float, aero: bool,
             repeat: int) -> list[dict]:
    """Our two batches, (a) 100 Hz and (b) 1 kHz physics, each warmed up then timed
    ``repeat`` times (:func:`best_of`); meant to run in a process without torch."""
    out = []
    for rate in (100, 1000):
        ours_batch(our_runs(states, params, WARMUP, aero, rate))  # warm-up, untimed
        runs = our_runs(states, params, duration, aero, rate)
        r = best_of(lambda runs=runs: ours_batch(runs), repeat)
        if not r["ok"]:
            raise RuntimeError(f"blfquad batch at {rate} Hz did not finish every flight: "
                               f"{r['exits']}")
        out.append(r)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--vehicles", type=int, default=1000)
    ap.add_argument("--duration", type=float, default=10.0,
                    help="s per flight (RotorPy takes ~17 ms CPU per 10 ms step at B = 1000 "
                         "with one torch thread; our per-call set-up of ~0.3 s wants >= 10 s "
                         "to amortise)")
    ap.add_argument("--repeat", type=int, default=1,
                    help="time every batch this many times and keep its best wall and CPU time")
    ap.add_argument("--torch-threads", type=int, default=None,
                    help="torch's intra-op threads (default: torch's own choice, all cores)")
    ap.add_argument("--no-aero", dest="aero", action="store_false",
                    help="both plants without aerodynamics (default: each with its own)")
    args = ap.parse_args()
    if args.vehicles < 1:
        raise SystemExit(f"--vehicles must be >= 1, got {args.vehicles}")
    if args.torch_threads is not None and args.torch_threads < 1:
        raise SystemExit(f"--torch-threads must be >= 1, got {args.torch_threads}")
    if args.repeat < 1:
        raise SystemExit(f"--repeat must be >= 1, got {args.repeat}")
    if not args.duration > 0:
        raise SystemExit(f"--duration must be > 0 s, got {args.duration}")
    why = missing_peer()
    if why is not None:
        print(f"RotorPy's batched simulator is not available ({why}): comparison skipped.\n"
              f"To compare, make a peer environment (nothing in blfquad needs torch):\n  {INSTALL}")
        return
    from importlib.metadata import version

    import torch

    from blfquad.adapters.rotorpy import hummingbird_params

    if args.torch_threads is not None:
        torch.set_num_threads(args.torch_threads)
    B, D = args.vehicles, args.duration
    params = hummingbird_params()
    params["motor_noise_std"] = 0.0  # ours has no motor noise (Hummingbird's default is 0 too)
    states = initial_states(B, params)
    print(f"RotorPy {version('rotorpy')}, torch {torch.__version__} "
          f"({torch.get_num_threads()} threads), blfquad {version('blfquad')}; "
          f"{os.cpu_count()} cores; B = {B}, {D:g} s, aero {'on' if args.aero else 'off'}")

    # ours first, in a fresh process that never loads torch: the two OpenMP runtimes (torch's,
    # and Numba's "omp" threading layer) in one process slow each other down (measured: a torch
    # run after one of our batch calls took 22 s wall instead of 3.4 s, then 2x its CPU time)
    with multiprocessing.get_context("spawn").Pool(1) as pool:
        ours = pool.apply(our_side, (states, params, D, args.aero, args.repeat))
    rotorpy_batch(states, params, WARMUP, args.aero)  # warm-up, untimed
    rows = [(f"RotorPy simulate_batch, rk4 100 Hz, {label}",
             best_of(lambda s=sensing, ti=tensor_idxs: rotorpy_batch(states, params, D,
                                                                     args.aero, s, ti),
                     args.repeat))
            for label, (sensing, tensor_idxs) in VARIANTS.items()]
    rows += [(f"blfquad simulate_batch, RK4 {rate} Hz, control 100 Hz", r)
             for rate, r in zip((100, 1000), ours)]

    vs = B * D  # vehicle-simulated-seconds per batch
    print(f"\n{f'batch (best of {args.repeat})':60s} {'wall s':>7s} {'CPU s':>7s} "
          f"{'worst':>7s} {'veh-s/wall-s':>12s} {'veh-s/CPU-s':>11s} {'RMS err cm':>10s} "
          f"{'gap cm':>7s}")
    for name, r in rows:
        print(f"{name:60s} {r['wall']:7.2f} {r['cpu']:7.2f} {r['worst']:7.2f} "
              f"{vs / r['wall']:12.4g} {vs / r['cpu']:11.4g} {100 * r['rms']:10.2f} "
              f"{100 * path_gap(rows[0][1], r):7.2f}")
    print("worst: the largest CPU time of the repeats; RMS err: position error to the circle "
          "over all vehicles and samples; gap: RMS distance to RotorPy-as-shipped's positions "
          "at the same times")
    shipped, fast_idx, stubbed = (r for _, r in rows[:3])
    print(f"\nRotorPy's numpy index arrays: {1 - fast_idx['cpu'] / shipped['cpu']:.0%} of its "
          f"CPU time; its IMU and the statedot it needs: "
          f"{1 - stubbed['cpu'] / fast_idx['cpu']:.0%} of the rest")
    rp_w = min(r["wall"] for _, r in rows[:3])
    rp_c = min(r["cpu"] for _, r in rows[:3])
    print("ours / RotorPy in vehicle-simulated-seconds per second, against it as shipped "
          "[against its fastest variant]:")
    for label, r, target in (("(a) equal physics step, 100 Hz:", rows[3][1], 10),
                             ("(b) ours 1 kHz vs its 100 Hz:  ", rows[4][1], 3)):
        print(f"  {label} {shipped['wall'] / r['wall']:6.1f}x wall [{rp_w / r['wall']:.1f}x]  "
              f"{shipped['cpu'] / r['cpu']:6.1f}x CPU [{rp_c / r['cpu']:.1f}x]   "
              f"issue #14 target >= {target}x")
    spread = max(r["rms"] for _, r in rows) - min(r["rms"] for _, r in rows)
    gap = max(path_gap(rows[0][1], r) for _, r in rows)
    print(f"RMS position errors agree within {100 * spread:.2f} cm, paths within {100 * gap:.2f} cm"
          + ("" if max(spread, gap) < 0.02 else
             "  -- NOT comparable flights: check before quoting"))
    exits = {name: r["exits"] for name, r in rows[:3] if r["exits"] != {"TIMEOUT"}}
    if exits:
        print(f"RotorPy runs that did not fly the whole duration (exit statuses): {exits}")


if __name__ == "__main__":
    main()
