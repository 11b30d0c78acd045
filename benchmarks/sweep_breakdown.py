"""Where a sweep chunk's time goes: the per-scenario set-up against the time loop.

Verification half car on the 50-element beam, class A road, dt = 1 ms, the default
basis (``n_modes="auto"``: 15 modes) with and without the static correction, 2 731
samples. A chunk is one call of ``jax.jit(jax.vmap(simulate))`` (what ``vb.sweep`` runs).
The set-up (modes, factorisation, start state, drive) is timed as the same program
run for a single step; the loop as the difference to the full run, per crossing-step.

Run: ``python benchmarks/sweep_breakdown.py [--chunk 128 256 512]``.
"""

from __future__ import annotations

import argparse

import jax

jax.config.update("jax_enable_x64", True)
import jax.numpy as jnp  # noqa: E402

import vbijax as vb  # noqa: E402
from vbijax._verify import HALF_BEAM, HALF_VEHICLE, _seed_road  # noqa: E402
from throughput import best_of as best  # noqa: E402  (this script's folder is on sys.path)


def chunk_program(beam, veh, road, n_steps: int, static_correction: bool = True):
    """``jax.jit(jax.vmap(...))`` of one crossing of ``n_steps`` steps keeping what a default sweep keeps."""
    points = jnp.array([HALF_BEAM["length"] / 2])

    def one(f):
        res = vb.simulate(beam.with_stiffness_factors(f), veh, speed=10.0, dt=1e-3, road=road,
                          duration=n_steps * 1e-3, saveat=vb.SaveAt(bridge_points=points),
                          static_correction=static_correction)
        return res.vehicle_acceleration, res.bridge_acceleration_at_points

    return jax.jit(jax.vmap(one))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--chunk", type=int, nargs="+", default=[128, 256, 512])
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args(argv)
    beam = vb.Beam.uniform(**HALF_BEAM)
    veh = vb.HalfCar(**HALF_VEHICLE)
    road = _seed_road(jax.random.PRNGKey(0))
    n_steps = 2730
    print("| static correction | chunk | whole chunk per crossing (ms) | set-up per crossing (ms) "
          "| loop per crossing-step (ns) |")
    print("|---|---|---|---|---|")
    for correction in (True, False):
        full = chunk_program(beam, veh, road, n_steps, correction)
        first = chunk_program(beam, veh, road, 1, correction)
        for chunk in args.chunk:
            factors = 1.0 - 0.3 * jax.random.uniform(jax.random.PRNGKey(1), (chunk, beam.n_elements))
            jax.block_until_ready((full(factors), first(factors)))
            t_full = best(lambda: full(factors), args.repeat)
            t_setup = best(lambda: first(factors), args.repeat)
            print(f"| {'on' if correction else 'off'} | {chunk} | {t_full / chunk * 1e3:.3f} | "
                  f"{t_setup / chunk * 1e3:.3f} | {(t_full - t_setup) / (chunk * (n_steps - 1)) * 1e9:.0f} |")


if __name__ == "__main__":
    main()
