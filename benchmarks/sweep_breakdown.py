"""Where a sweep chunk's time goes: per-scenario set-up against the time loop.

Seed half car on the 50-element beam, class A road, dt = 1 ms, 12 modes.
One compiled chunk runs at two speeds (10 and 40 m/s: 2 731 and 683
samples); the difference gives the time per step, the rest the fixed cost
(modal set-up, factorisation, start state, drive), both per crossing.

Run: ``python benchmarks/sweep_breakdown.py [--chunk 128 256 512]``.
"""

from __future__ import annotations

import argparse
import time

import jax

jax.config.update("jax_enable_x64", True)
import numpy as np  # noqa: E402

import vbijax as vb  # noqa: E402
from vbijax import _sweep  # noqa: E402
from vbijax._verify import HALF_BEAM, HALF_VEHICLE, _seed_road  # noqa: E402


def chunk_time(beam, veh, road, factors, speed, repeat):
    """Best wall time (s) of one compiled chunk and its step count."""
    seen = {}
    run = _sweep._run_chunk

    def timed(*args, **kwargs):
        out = jax.block_until_ready(run(*args, **kwargs))
        times = []
        for _ in range(repeat):
            t0 = time.perf_counter()
            jax.block_until_ready(run(*args, **kwargs))
            times.append(time.perf_counter() - t0)
        seen["t"], seen["n"] = min(times), kwargs["n_steps"]
        return out

    _sweep._run_chunk = timed
    try:
        vb.sweep(beam, veh, factors, speed=speed, dt=1e-3, road=road, n_modes=12, chunk_size=len(factors),
                 progress=False)
    finally:
        _sweep._run_chunk = run
    return seen["t"], seen["n"]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--chunk", type=int, nargs="+", default=[128, 256, 512])
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args(argv)
    beam = vb.Beam.uniform(**HALF_BEAM)
    veh = vb.HalfCar(**HALF_VEHICLE)
    road = _seed_road(jax.random.PRNGKey(0))
    print("| chunk | chunk time (ms) | per crossing-step (ns) | fixed per crossing (ms) |")
    print("|---|---|---|---|")
    for chunk in args.chunk:
        factors = np.asarray(1.0 - 0.3 * jax.random.uniform(jax.random.PRNGKey(1), (chunk, beam.n_elements)))
        t_long, n_long = chunk_time(beam, veh, road, factors, 10.0, args.repeat)
        t_short, n_short = chunk_time(beam, veh, road, factors, 40.0, args.repeat)
        per_step = (t_long - t_short) / (n_long - n_short)
        fixed = t_long - per_step * n_long
        print(f"| {chunk} | {t_long * 1e3:.1f} | {per_step / chunk * 1e9:.0f} | {fixed / chunk * 1e3:.3f} |")


if __name__ == "__main__":
    main()
