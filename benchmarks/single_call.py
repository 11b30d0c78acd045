"""What one eager ``vb.simulate`` costs beyond its compiled run, and what a loop over speeds compiles.

Verification half car on the 50-element beam, class A road, dt = 1 ms, defaults
(``n_modes="auto"``: 15 corrected modes). "Compiled run": the compiled program
of the exact step count called directly (``_run`` lowered and compiled ahead of
time), the lower bound of any call. "Warm simulate": the plain
``vb.simulate(beam, car, speed=..., dt=1e-3, road=road)`` after a first call:
at 10 m/s (2 730 steps), the program's first step count, run exactly; at
11 m/s (2 482 steps), a later one, run on its 2 560-step bucket and trimmed
(``vbijax._step_buckets``).
The two are timed alternately (this machine's speed drifts by tens of percent
within minutes) and the medians of ``--repeat`` pairs are printed, with the
median of the pairwise differences. Then a loop over ``--speeds`` speeds from
8 to 16 m/s from a cold start: programs compiled and total time.

Run: ``python benchmarks/single_call.py [--repeat 200] [--speeds 20]``.
"""

from __future__ import annotations

import argparse
import platform
import time

import jax

jax.config.update("jax_enable_x64", True)
import numpy as np  # noqa: E402

import vbijax as vb  # noqa: E402
from vbijax import _simulate  # noqa: E402
from vbijax._beam import undamaged_eigen  # noqa: E402
from vbijax._step_buckets import bucket_steps  # noqa: E402
from vbijax._verify import HALF_BEAM, HALF_VEHICLE, _seed_road  # noqa: E402


def exact_program(beam, car, road, speed: float, n_steps: int):
    """The compiled run of exactly ``n_steps`` steps and its arguments (what a caller's trace runs)."""
    moving = _simulate._vehicles(car, speed, 0.0, 0.0)
    args = jax.tree_util.tree_map(jax.numpy.asarray, (beam, moving, road, vb.LinearContact(), 1e-3, 9.81,
                                                      undamaged_eigen(beam), np.zeros(0), np.zeros(0)))
    kw = dict(integrator=vb.HHT(), n_steps=n_steps, n_modes=vb.auto_n_modes(beam, 1e-3), static_correction=True)
    return _simulate._run.lower(*args, None, **kw).compile(), (*args, None)


def paired_times(a, b, repeat: int):
    """Wall times (s) of ``a()`` and ``b()`` called alternately, ``repeat`` pairs: (repeat, 2)."""
    out = np.empty((repeat, 2))
    for i in range(repeat):
        for j, f in enumerate((a, b)):
            t0 = time.perf_counter()
            jax.block_until_ready(f())
            out[i, j] = time.perf_counter() - t0
    return out


def speed_loop(beam, car, road, n_speeds: int):
    """Programs compiled and wall time (s) of a cold loop over ``n_speeds`` speeds in [8, 16] m/s."""
    jax.clear_caches()
    t0 = time.perf_counter()
    counts = []
    for s in np.linspace(8.0, 16.0, n_speeds):
        counts.append(jax.block_until_ready(vb.simulate(beam, car, speed=float(s), dt=1e-3, road=road)).t.shape[0] - 1)
    return _simulate._run._cache_size(), time.perf_counter() - t0, len({bucket_steps(n) for n in counts})


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=200)
    ap.add_argument("--speeds", type=int, default=20)
    args = ap.parse_args(argv)
    beam, car = vb.Beam.uniform(**HALF_BEAM), vb.HalfCar(**HALF_VEHICLE)
    road = _seed_road(jax.random.PRNGKey(0))

    print(f"machine: {platform.processor() or platform.machine()}, {jax.device_count()} {jax.default_backend()} "
          f"device(s), jax {jax.__version__}")
    print("| speed | steps run | compiled run, exact (ms) | warm `vb.simulate` (ms) | difference (ms) |")
    print("|---|---|---|---|---|")
    for speed in (10.0, 11.0):
        def warm(speed=speed):
            return vb.simulate(beam, car, speed=speed, dt=1e-3, road=road)

        n = warm().t.shape[0] - 1
        compiled, cargs = exact_program(beam, car, road, speed, n)
        t = paired_times(lambda: compiled(*cargs), warm, args.repeat) * 1e3
        med = np.median(t, axis=0)
        runs = f"{n}" if speed == 10.0 else f"{bucket_steps(n)} for {n}"
        print(f"| {speed:g} m/s | {runs} | {med[0]:.2f} | {med[1]:.2f} | {np.median(t[:, 1] - t[:, 0]):.2f} |")
    programs, wall, buckets = speed_loop(beam, car, road, args.speeds)
    print(f"\nloop over {args.speeds} speeds, 8–16 m/s, cold: {programs} programs compiled "
          f"({buckets} buckets), {wall:.1f} s in all")


if __name__ == "__main__":
    main()
