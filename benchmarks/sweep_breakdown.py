"""Where a sweep chunk's time goes: the per-scenario set-up against the time loop.

Seed half car on the 50-element beam, class A road, dt = 1 ms, 12 modes,
2 731 samples. For each chunk size: the chunk's set-up (modes,
factorisation, start state, drive; one ``vmap``-ed call), its time loop
alone, and the loops of two chunks run at once from two threads (what
``vb.sweep`` does on a 2-core CPU), as time per crossing and per
crossing-step.

Run: ``python benchmarks/sweep_breakdown.py [--chunk 128 256 512]``.
"""

from __future__ import annotations

import argparse
from concurrent.futures import ThreadPoolExecutor

import jax

jax.config.update("jax_enable_x64", True)
import numpy as np  # noqa: E402

import vbijax as vb  # noqa: E402
from vbijax import _sweep  # noqa: E402
from vbijax._verify import HALF_BEAM, HALF_VEHICLE, _seed_road  # noqa: E402
from throughput import best_of as best  # noqa: E402  (this script's folder is on sys.path)


def chunk_calls(beam, veh, road, factors):
    """The set-up and loop calls of one chunk, as vb.sweep makes them."""
    seen = {}
    setup = _sweep._setup_chunk

    def spy(*args, **kwargs):
        seen["args"], seen["kwargs"] = args, kwargs
        return setup(*args, **kwargs)

    loop = _sweep._loop_chunk

    def spy_loop(*args, **kwargs):
        seen["loop_kwargs"] = kwargs
        return loop(*args, **kwargs)

    _sweep._setup_chunk, _sweep._loop_chunk = spy, spy_loop
    try:
        vb.sweep(beam, veh, factors, speed=10.0, dt=1e-3, road=road, n_modes=12, chunk_size=len(factors),
                 progress=False, workers=1)
    finally:
        _sweep._setup_chunk, _sweep._loop_chunk = setup, loop
    prepared = jax.block_until_ready(setup(*seen["args"], **seen["kwargs"]))
    return (lambda: setup(*seen["args"], **seen["kwargs"])), (lambda: loop(*prepared, **seen["loop_kwargs"]))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--chunk", type=int, nargs="+", default=[128, 256, 512])
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args(argv)
    beam = vb.Beam.uniform(**HALF_BEAM)
    veh = vb.HalfCar(**HALF_VEHICLE)
    road = _seed_road(jax.random.PRNGKey(0))
    n_steps = 2730
    print("| chunk | set-up per crossing (ms) | loop alone per crossing-step (ns) |"
          " two loops at once, per crossing-step (ns) |")
    print("|---|---|---|---|")
    with ThreadPoolExecutor(2) as pool:
        for chunk in args.chunk:
            factors = np.asarray(1.0 - 0.3 * jax.random.uniform(jax.random.PRNGKey(1), (chunk, beam.n_elements)))
            setup, loop = chunk_calls(beam, veh, road, factors)
            t_setup = best(setup, args.repeat)
            t_loop = best(loop, args.repeat)
            t_two = best(lambda: [f.result() for f in [pool.submit(loop) for _ in range(2)]], args.repeat)
            print(f"| {chunk} | {t_setup / chunk * 1e3:.3f} | {t_loop / (chunk * n_steps) * 1e9:.0f} |"
                  f" {t_two / (2 * chunk * n_steps) * 1e9:.0f} |")


if __name__ == "__main__":
    main()
