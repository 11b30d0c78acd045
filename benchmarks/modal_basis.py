"""Accuracy of the default modal basis (``n_modes="auto"`` with the static correction) against all modes.

Abuodeh & Redmond's two verification cases (``vbijax._verify``) at Δt = 2, 1,
0.5 and 0.25 ms. Prints a Markdown table of the largest error over the run,
relative to the peak, of the vehicle acceleration, the midspan acceleration
and the midspan displacement, and the same for a plain truncation (no
correction) at the same size.

Run: ``python benchmarks/modal_basis.py``.
"""

from __future__ import annotations

import jax

jax.config.update("jax_enable_x64", True)
import jax.numpy as jnp  # noqa: E402

import vbijax as vb  # noqa: E402
from vbijax._verify import HALF_BEAM, HALF_VEHICLE, QUARTER_BEAM, _seed_road  # noqa: E402

FIELDS = ("vehicle_acceleration", "bridge_acceleration_at_points", "bridge_displacement_at_points")


def errors(res, ref):
    return [float(jnp.max(jnp.abs(getattr(res, f) - getattr(ref, f))) / jnp.max(jnp.abs(getattr(ref, f))))
            for f in FIELDS]


def main():
    cases = [("verification half car, class A", vb.Beam.uniform(**HALF_BEAM), vb.HalfCar(**HALF_VEHICLE),
              _seed_road(jax.random.PRNGKey(0))),
             ("quarter car (undamped beam), smooth", vb.Beam.uniform(**QUARTER_BEAM),
              vb.SprungMass(mass=1200.0, stiffness=5e5), None)]
    print("| case | Δt | modes kept (of all) | vehicle acc. | midspan acc. | midspan displ. "
          "| uncorrected: vehicle | midspan displ. |")
    print("|---|---|---|---|---|---|---|---|")
    for name, beam, veh, road in cases:
        for dt in (2e-3, 1e-3, 5e-4, 2.5e-4):
            run = dict(speed=10.0, dt=dt, road=road, saveat=vb.SaveAt(bridge_points=[float(beam.length) / 2]))
            ref = vb.simulate(beam, veh, n_modes=None, **run)
            res = vb.simulate(beam, veh, **run)
            n = res.modal_stiffness.shape[0]
            plain = vb.simulate(beam, veh, n_modes=n, static_correction=False, **run)
            e, p = errors(res, ref), errors(plain, ref)
            print(f"| {name} | {dt * 1e3:g} ms | {n} ({beam.free_dofs.size}) | {e[0]:.1e} | {e[1]:.1e} | {e[2]:.1e} "
                  f"| {p[0]:.1e} | {p[2]:.1e} |", flush=True)
            name = ""


if __name__ == "__main__":
    main()
