"""Abuodeh & Redmond's two verification cases (Abuodeh & Redmond, Sect. 8.3).

Quarter car (Yang, Lin & Yau 2004): L = 25 m, EI = 2.75e10·0.12 N·m²,
4800 kg/m, no damping; sprung mass 1200 kg on 500 kN/m at 10 m/s; smooth.
Half car (Locke): L = 21.3 m, E = 200 GPa, I = 0.0842 m⁴, 5600 kg/m, ξ = 3 %;
Abuodeh & Redmond's vehicle at 10 m/s on an ISO 8608 class A road (G_d = 32e-6 m³,
0.001–10 cycles/m at Δn = 1/L). Both: 50 elements, all bridge modes (the
finite-element model exactly, as the peer codes solve it), HHT α = −0.41421,
Δt = 1 ms.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import jax
import numpy as np

from ._beam import Beam
from ._integrator import HHT
from ._road import iso8608
from ._simulate import simulate
from ._spectrum import spectral_peak
from ._vehicle import HalfCar, SprungMass

DT = 1e-3
QUARTER_BEAM = dict(length=25.0, E=2.75e10, I=0.12, mass_per_length=4800.0, n_elements=50)
HALF_BEAM = dict(length=21.3, E=200e9, I=0.0842, mass_per_length=5600.0, n_elements=50, damping_ratio=0.03)
HALF_VEHICLE = dict(
    body_mass=12404.0, pitch_inertia=172160.0, front_axle_mass=725.4, rear_axle_mass=725.4,
    front_suspension_stiffness=727812.0, rear_suspension_stiffness=1969034.0,
    front_tyre_stiffness=1972900.0, rear_tyre_stiffness=4735000.0, front_distance=3.0, rear_distance=3.0,
)
#: Values Abuodeh & Redmond report (Sect. 8.3).
SEED = {
    "quarter": {"bridge_f1": 2.08, "vehicle_f": (3.25,), "veh_peak": (2.20, 0.0113), "bridge_peak": (1.99, 0.00880)},
    "half": {"bridge_f1": 6.00, "vehicle_f": (1.27, 2.17, 9.75, 15.4), "veh_peak": (3.66, 13.7),
             "bridge_peak": (6.22, 0.0947)},
}


@dataclass
class Case:
    name: str
    beam: Beam
    vehicle: object
    result: object
    midspan: float

    def peaks(self):
        acc_v = np.asarray(self.result.vehicle_acceleration[:, 0])
        acc_b = np.asarray(self.result.bridge_acceleration(self.midspan))
        n_fft = 1 << int(math.ceil(math.log2(acc_v.size)))
        return spectral_peak(acc_v, DT, n_fft=n_fft), spectral_peak(acc_b, DT)


def quarter_car_case() -> Case:
    beam = Beam.uniform(**QUARTER_BEAM)
    veh = SprungMass(mass=1200.0, stiffness=5e5)
    res = simulate(beam, veh, speed=10.0, dt=DT, integrator=HHT(alpha=-0.41421), n_modes=None)
    return Case("quarter", beam, veh, res, 12.5)


def _seed_road(key):
    return iso8608(key, "A", length=36.0, start=-7.0, gd=32e-6, band=(0.001, 10.0), dn=1.0 / 21.3)


def half_car_case(seed: int = 0) -> Case:
    beam = Beam.uniform(**HALF_BEAM)
    veh = HalfCar(**HALF_VEHICLE)
    res = simulate(beam, veh, speed=10.0, dt=DT, road=_seed_road(jax.random.PRNGKey(seed)),
                   integrator=HHT(alpha=-0.41421), n_modes=None)
    return Case("half", beam, veh, res, 21.3 / 2)


def half_car_ensemble(n_roads: int = 32):
    """DFT peaks of the half car over ``n_roads`` class A realisations (one vmapped run).

    Returns arrays (n_roads,) of vehicle peak frequency/amplitude and bridge
    peak frequency/amplitude.
    """
    beam = Beam.uniform(**HALF_BEAM)
    veh = HalfCar(**HALF_VEHICLE)
    duration = (21.3 + 6.0) / 10.0

    @jax.jit
    def one(key):
        res = simulate(beam, veh, speed=10.0, dt=DT, road=_seed_road(key), integrator=HHT(alpha=-0.41421),
                       duration=duration, n_modes=None)
        return res.vehicle_acceleration[:, 0], res.bridge_acceleration(21.3 / 2)

    acc_v, acc_b = jax.vmap(one)(jax.random.split(jax.random.PRNGKey(1), n_roads))
    n_fft = 1 << int(math.ceil(math.log2(acc_v.shape[1])))
    pv = np.array([spectral_peak(a, DT, n_fft=n_fft) for a in np.asarray(acc_v)])
    pb = np.array([spectral_peak(a, DT) for a in np.asarray(acc_b)])
    return pv[:, 0], pv[:, 1], pb[:, 0], pb[:, 1]


def ensemble_rows(ens) -> list[str]:
    fv, av, fb, ab = ens
    n = fv.size

    def band(x, fmt):
        lo, med, hi = np.percentile(x, [5, 50, 95])
        return f"{med:{fmt}} ({lo:{fmt}}–{hi:{fmt}})"

    s = SEED["half"]
    return [
        f"| half car over {n} class A roads: median (5–95 %) | vehicle DFT peak frequency (Hz) | "
        f"{s['veh_peak'][0]:.2f} | {band(fv, '.2f')} |",
        f"| | vehicle DFT peak amplitude (m/s²) | {s['veh_peak'][1]:g} | {band(av, '.3g')} |",
        f"| | bridge DFT peak frequency (Hz) | {s['bridge_peak'][0]:.2f} | {band(fb, '.2f')} |",
        f"| | bridge DFT peak amplitude (m/s²) | {s['bridge_peak'][1]:g} | {band(ab, '.3g')} |",
    ]


def table(cases, ensemble=None) -> str:
    rows = ["| case | quantity | Abuodeh & Redmond | vbijax |", "|---|---|---|---|"]
    for c in cases:
        s = SEED[c.name]
        f_b = float(c.beam.natural_frequencies(1)[0])
        f_v = np.asarray(c.vehicle.natural_frequencies())
        (fv, av), (fb, ab) = c.peaks()
        label = "quarter car (Yang et al.)" if c.name == "quarter" else "half car (Locke), class A, ξ = 3 %"
        rows += [
            f"| {label} | bridge f₁ (Hz) | {s['bridge_f1']:.2f} | {f_b:.3f} |",
            f"| | vehicle frequencies on rigid ground (Hz) | {', '.join(f'{x:g}' for x in s['vehicle_f'])} | "
            f"{', '.join(f'{x:.2f}' for x in f_v)} |",
            f"| | vehicle acceleration DFT peak: frequency (Hz) | {s['veh_peak'][0]:.2f} | {fv:.3f} |",
            f"| | vehicle acceleration DFT peak: amplitude (m/s²) | {s['veh_peak'][1]:g} | {av:.4g} |",
            f"| | bridge midspan acceleration DFT peak: frequency (Hz) | {s['bridge_peak'][0]:.2f} | {fb:.3f} |",
            f"| | bridge midspan acceleration DFT peak: amplitude (m/s²) | {s['bridge_peak'][1]:g} | {ab:.4g} |",
        ]
    if ensemble is not None:
        rows += ensemble_rows(ensemble)
    return "\n".join(rows)


def run(out: Path, progress=print) -> str:
    """Run both cases, write ``fig_8_4.png``, ``fig_8_5.png`` and ``verification.md`` into ``out``."""
    from ._plot import plot_verification

    out.mkdir(parents=True, exist_ok=True)
    progress("quarter car (Yang, Lin & Yau 2004) ...")
    qc = quarter_car_case()
    progress("half car (Locke) on a class A road ...")
    hc = half_car_case()
    progress("half car over 32 road realisations (vmapped) ...")
    ens = half_car_ensemble(32)
    for case, fig_name in ((qc, "fig_8_4.png"), (hc, "fig_8_5.png")):
        fig = plot_verification(case.result, case.midspan, title=f"{case.name} car (Abuodeh & Redmond's Fig. {fig_name[4:7].replace('_', '.')})")
        fig.savefig(out / fig_name, dpi=120)
    text = (
        "# vbijax verification against Abuodeh & Redmond (Abuodeh & Redmond, Sect. 8.3)\n\n"
        "One-sided DFT amplitude |X|/N; the vehicle spectrum is zero-padded to the next power of two.\n"
        "HHT α = −0.41421, Δt = 1 ms, 50 elements. The half car's road is one class A realisation\n"
        "(G_d = 32e-6 m³, key 0): its peaks depend on the realisation, so the spread over 32 more\n"
        "realisations is given too.\n\n" + table([qc, hc], ens) + "\n"
    )
    (out / "verification.md").write_text(text, encoding="utf-8")
    return text
