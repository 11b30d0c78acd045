"""Hand-coded NumPy reference VBI solver, written the way peer codes do it.

The half car of Locke (Abuodeh & Redmond, ch. 8) crossing the
simply supported 21.3 m beam. Unlike vbijax (modal bridge, diagonal bridge
block, an n_axles × n_axles contact solve per step) this code assembles the
full coupled finite-element system in physical coordinates,

    z = [u (beam DOFs left after the support constraints), y (bounce, pitch, front axle, rear axle)],

rebuilds the time-varying coupled stiffness K(t) and damping C(t) from the
Hermite shape functions at the axle positions at every time step, and solves
the full (n_free + 4)² effective system densely with ``np.linalg.solve``.

Physics (identical to vbijax):

* beam: 2-node Hermite Euler–Bernoulli elements, consistent mass, per-element
  EI factors (damage), pinned at both ends (deflection DOFs of the end nodes
  removed); Rayleigh damping ``C_b = α_R M_b + β_R K_b`` with α_R, β_R from ξ
  and modes 1 and 2 of the *undamaged* beam, K_b the damaged stiffness;
* half car: DOFs from static equilibrium, up positive, pitch positive when the
  front rises; suspensions join body points ``y_b ± lever·θ`` to the axles;
* linear bilateral tyres, force (compression positive, static part included)
  ``P_j = k_j (δ_s,j + w(x_j) + r(x_j) − y_axle,j) + c_j (ẇ(x_j) + ṙ(x_j) − ẏ_axle,j)``,
  ``w(x_j) = N_j·u`` by Hermite interpolation (N_j = 0 off the span); P_j acts
  downward on the beam through N_j and upward on the axle;
* road ``r(x)`` by linear interpolation, ``ṙ = v · slope``;
* start: vehicle at rest in static equilibrium on the road, beam undeformed and
  at rest, first axle at x = 0, rear axle a + b behind; end when the rear axle
  reaches x = L;
* HHT-α: ``M a₁ + (1+α)(C₁ v₁ + K₁ u₁ − F₁) − α(C₀ v₀ + K₀ u₀ − F₀) = 0``,
  ``β = (1−α)²/4``, ``γ = 1/2 − α``, the contact terms inside K(t), C(t) and
  F(t) taken at the time they belong to.

Run ``python benchmarks/numpy_reference.py`` to time one full crossing.
"""

from __future__ import annotations

import math
import time

import numpy as np

# Verification half-car case.
BEAM = {"length": 21.3, "E": 200e9, "I": 0.0842, "mass_per_length": 5600.0, "n_elements": 50,
        "damping_ratio": 0.03}
HALF_CAR = {
    "body_mass": 12404.0, "pitch_inertia": 172160.0, "front_axle_mass": 725.4, "rear_axle_mass": 725.4,
    "front_suspension_stiffness": 727812.0, "rear_suspension_stiffness": 1969034.0,
    "front_tyre_stiffness": 1972900.0, "rear_tyre_stiffness": 4735000.0, "front_distance": 3.0,
    "rear_distance": 3.0, "front_suspension_damping": 0.0, "rear_suspension_damping": 0.0,
    "front_tyre_damping": 0.0, "rear_tyre_damping": 0.0,
}
GRAVITY = 9.81


# ----------------------------------------------------------------------------- beam
def hermite(xi, le):
    """Cubic Hermite shape functions (w₁, θ₁, w₂, θ₂) at local coordinate xi ∈ [0, 1]."""
    xi2, xi3 = xi * xi, xi * xi * xi
    return np.array([1.0 - 3.0 * xi2 + 2.0 * xi3, le * (xi - 2.0 * xi2 + xi3), 3.0 * xi2 - 2.0 * xi3,
                     le * (xi3 - xi2)])


def locate(x, length, n_el):
    """Element index and local coordinate of position x (clamped to the span)."""
    le = length / n_el
    s = x / le
    e = int(min(max(math.floor(s), 0), n_el - 1))
    return e, min(max(s - e, 0.0), 1.0)


def beam_matrices(length, ei, m, n_el):
    """Global (2(n_el+1))² stiffness and consistent mass for per-element EI and mass per length."""
    le = length / n_el
    n_dof = 2 * (n_el + 1)
    k0 = np.array([[12.0, 6 * le, -12.0, 6 * le], [6 * le, 4 * le**2, -6 * le, 2 * le**2],
                   [-12.0, -6 * le, 12.0, -6 * le], [6 * le, 2 * le**2, -6 * le, 4 * le**2]]) / le**3
    m0 = np.array([[156.0, 22 * le, 54.0, -13 * le], [22 * le, 4 * le**2, 13 * le, -3 * le**2],
                   [54.0, 13 * le, 156.0, -22 * le], [-13 * le, -3 * le**2, -22 * le, 4 * le**2]]) * le / 420.0
    K = np.zeros((n_dof, n_dof))
    M = np.zeros((n_dof, n_dof))
    for e in range(n_el):
        d = slice(2 * e, 2 * e + 4)
        K[d, d] += ei[e] * k0
        M[d, d] += m[e] * m0
    return K, M


def generalised_eigenvalues(K, M):
    """ω² of K φ = ω² M φ (ascending) by Cholesky reduction."""
    L = np.linalg.cholesky(M)
    Li = np.linalg.inv(L)
    A = Li @ K @ Li.T
    return np.linalg.eigvalsh(0.5 * (A + A.T))


# -------------------------------------------------------------------------- vehicle
def half_car_matrices(p):
    """Mass, damping, stiffness (4×4, tyres removed), contact matrix (2×4), tyre k, c, axle offsets."""
    a, b = p["front_distance"], p["rear_distance"]
    front = np.array([1.0, a, -1.0, 0.0])   # front suspension stretch: y_b + a θ − y_f
    rear = np.array([1.0, -b, 0.0, -1.0])   # rear suspension stretch:  y_b − b θ − y_r
    M = np.diag([p["body_mass"], p["pitch_inertia"], p["front_axle_mass"], p["rear_axle_mass"]])
    K = p["front_suspension_stiffness"] * np.outer(front, front) + p["rear_suspension_stiffness"] * np.outer(rear, rear)
    C = p["front_suspension_damping"] * np.outer(front, front) + p["rear_suspension_damping"] * np.outer(rear, rear)
    Lc = np.array([[0.0, 0.0, 1.0, 0.0], [0.0, 0.0, 0.0, 1.0]])
    kt = np.array([p["front_tyre_stiffness"], p["rear_tyre_stiffness"]])
    ct = np.array([p["front_tyre_damping"], p["rear_tyre_damping"]])
    offsets = np.array([0.0, a + b])
    return M, C, K, Lc, kt, ct, offsets


def static_axle_loads(M, K, Lc, kt, g):
    """Static tyre forces (N, compression positive) on flat rigid ground."""
    kg = K + Lc.T @ (kt[:, None] * Lc)
    rigid = np.linalg.solve(kg, Lc.T @ kt)          # unit rigid lift of every tyre top
    y = np.linalg.solve(kg, -g * (M @ rigid))
    return -kt * (Lc @ y)


# ---------------------------------------------------------------------------- solver
def simulate_numpy(stiffness_factors, speed, dt, road_x, road_r, alpha=-0.41421, n_steps=None,
                   beam=None, vehicle=None, gravity=GRAVITY):
    """One crossing of the verification half car, full coupled FE system solved densely per step.

    ``stiffness_factors`` (n_elements,) EI multipliers; ``speed`` m/s; ``dt`` s;
    ``road_x``, ``road_r`` road stations (m) and elevations (m); ``alpha`` HHT
    parameter; ``n_steps`` defaults to the crossing (rear axle at x = L).
    Returns a dict: ``t`` (n_t,), ``vehicle_acceleration`` (n_t, 4) absolute,
    gravity excluded (bounce, pitch, front axle, rear axle),
    ``contact_force`` (n_t, 2) N compression positive (static load included),
    ``midspan_displacement`` (n_t,) m (total, static sag included).
    """
    bp = dict(BEAM if beam is None else beam)
    vp = dict(HALF_CAR if vehicle is None else vehicle)
    L, n_el, xi_d = bp["length"], bp["n_elements"], bp["damping_ratio"]
    le = L / n_el
    road_x = np.asarray(road_x, float)
    road_r = np.asarray(road_r, float)
    f = np.asarray(stiffness_factors, float)
    ei0 = np.full(n_el, bp["E"] * bp["I"])
    mpl = np.full(n_el, bp["mass_per_length"])

    # Beam, pinned at both ends: drop the deflection DOFs of the end nodes.
    n_dof = 2 * (n_el + 1)
    free = np.array([d for d in range(n_dof) if d not in (0, 2 * n_el)])
    nb = free.size
    Kb_full, Mb_full = beam_matrices(L, ei0 * f, mpl, n_el)
    Kb, Mb = Kb_full[np.ix_(free, free)], Mb_full[np.ix_(free, free)]
    # Rayleigh coefficients from the undamaged beam's modes 1 and 2.
    Ku_full, _ = beam_matrices(L, ei0, mpl, n_el)
    w2 = generalised_eigenvalues(Ku_full[np.ix_(free, free)], Mb)
    w1, w2_ = math.sqrt(w2[0]), math.sqrt(w2[1])
    a_r = xi_d * 2.0 * w1 * w2_ / (w1 + w2_)
    b_r = xi_d * 2.0 / (w1 + w2_)
    Cb = a_r * Mb + b_r * Kb
    # Map full beam DOF -> row in z (−1: constrained).
    row = -np.ones(n_dof, int)
    row[free] = np.arange(nb)

    # Vehicle.
    Mv, Cv, Kv, Lc, kt, ct, offsets = half_car_matrices(vp)
    nv = Mv.shape[0]
    n_ax = kt.size
    Ps = static_axle_loads(Mv, Kv, Lc, kt, gravity)
    ds = Ps / kt                                         # static tyre compression
    axle_dof = nb + np.argmax(Lc, axis=1)                # z index of each axle DOF

    # Constant parts of the coupled system.
    n = nb + nv
    M = np.zeros((n, n))
    M[:nb, :nb], M[nb:, nb:] = Mb, Mv
    K_const = np.zeros((n, n))
    K_const[:nb, :nb], K_const[nb:, nb:] = Kb, Kv
    C_const = np.zeros((n, n))
    C_const[:nb, :nb], C_const[nb:, nb:] = Cb, Cv

    # Time grid and kinematics.
    if n_steps is None:
        duration = (L + offsets.max()) / speed
        n_steps = max(math.ceil(duration / dt - 1e-6), 1)
    t = dt * np.arange(n_steps + 1)
    x_axles = t[:, None] * speed - offsets[None, :]      # first axle at x = 0 at t = 0
    r_all = np.interp(x_axles, road_x, road_r)
    seg = np.clip(np.searchsorted(road_x, x_axles, side="right") - 1, 0, road_x.size - 2)
    rd_all = (road_r[seg + 1] - road_r[seg]) / (road_x[seg + 1] - road_x[seg]) * speed

    def contact_vectors(i):
        """(n_ax, n) vectors g_j with g_j·z = w(x_j) − y_axle,j (the gap change minus the road)."""
        G = np.zeros((n_ax, n))
        for j in range(n_ax):
            x = x_axles[i, j]
            if 0.0 <= x <= L:
                e, xi = locate(x, L, n_el)
                N = hermite(xi, le)
                for a in range(4):
                    r = row[2 * e + a]
                    if r >= 0:
                        G[j, r] += N[a]
            G[j, axle_dof[j]] -= 1.0
        return G

    def assemble(i):
        """Coupled K(t_i), C(t_i), F(t_i) with the tyres included."""
        G = contact_vectors(i)
        K = K_const + G.T @ (kt[:, None] * G)
        C = C_const + G.T @ (ct[:, None] * G)
        # Tyre force = k (δ_s + G z + r) + c (G ż + ṙ); G z part is in K, C; the rest is load.
        # On the beam the whole force acts downward; on the vehicle its static part balances gravity.
        p_ext = kt * (ds + r_all[i]) + ct * rd_all[i]        # (n_ax,) force with z = 0
        F = -G.T @ p_ext                                       # G has −1 at the axle: +p_ext there
        F[axle_dof] -= Ps                                      # gravity on the vehicle, minus static load
        return K, C, F, G

    def tyre_forces(G, i, z, zd):
        return kt * (ds + G @ z + r_all[i]) + ct * (G @ zd + rd_all[i])

    # Start: vehicle at rest in static equilibrium on the road, beam undeformed.
    z = np.zeros(n)
    zd = np.zeros(n)
    y0 = np.linalg.solve(Kv + Lc.T @ (kt[:, None] * Lc), Lc.T @ (kt * r_all[0]))
    z[nb:] = y0
    K0, C0, F0, G0 = assemble(0)
    zdd = np.linalg.solve(M, F0 - C0 @ zd - K0 @ z)

    # Midspan interpolation vector.
    e_m, xi_m = locate(0.5 * L, L, n_el)
    Nm = hermite(xi_m, le)
    mid = np.zeros(n)
    for a in range(4):
        r = row[2 * e_m + a]
        if r >= 0:
            mid[r] = Nm[a]

    out_acc = np.empty((n_steps + 1, nv))
    out_p = np.empty((n_steps + 1, n_ax))
    out_mid = np.empty(n_steps + 1)
    out_acc[0], out_p[0], out_mid[0] = zdd[nb:], tyre_forces(G0, 0, z, zd), mid @ z

    beta = 0.25 * (1.0 - alpha) ** 2
    gamma = 0.5 - alpha
    a1 = 1.0 + alpha
    res0 = C0 @ zd + K0 @ z - F0                             # C₀ v₀ + K₀ u₀ − F₀
    for i in range(1, n_steps + 1):
        K1, C1, F1, G1 = assemble(i)
        zp = z + dt * zd + dt * dt * (0.5 - beta) * zdd       # predictors
        zdp = zd + dt * (1.0 - gamma) * zdd
        A = M + a1 * (gamma * dt * C1 + beta * dt * dt * K1)
        rhs = a1 * (F1 - C1 @ zdp - K1 @ zp) + alpha * res0
        zdd = np.linalg.solve(A, rhs)
        z = zp + beta * dt * dt * zdd
        zd = zdp + gamma * dt * zdd
        res0 = C1 @ zd + K1 @ z - F1
        out_acc[i], out_p[i], out_mid[i] = zdd[nb:], tyre_forces(G1, i, z, zd), mid @ z

    return {"t": t, "vehicle_acceleration": out_acc, "contact_force": out_p, "midspan_displacement": out_mid}


# ------------------------------------------------------------------------- benchmark
def seed_inputs(seed=0):
    """Damaged-beam factors and a class A road (vbijax's ``iso8608``, key ``seed``), as NumPy arrays."""
    import jax

    jax.config.update("jax_enable_x64", True)
    import vbijax as vb

    beam = vb.Beam.uniform(**BEAM)
    f = np.asarray(vb.zone_factors(beam, 10.0, 12.5, 0.3))
    road = vb.iso8608(jax.random.PRNGKey(seed), "A", length=36.0, start=-7.0)
    return f, np.asarray(road.x), np.asarray(road.elevation)


def crossing_times(n=3, inputs=None):
    """Wall-clock seconds of ``n`` full crossings (2731 samples, dt = 1 ms, 10 m/s)."""
    f, rx, rr = seed_inputs() if inputs is None else inputs
    times = []
    for _ in range(n):
        t0 = time.perf_counter()
        out = simulate_numpy(f, 10.0, 1e-3, rx, rr, alpha=-0.41421)
        times.append(time.perf_counter() - t0)
    assert out["t"].shape == (2731,)
    return times


def time_numpy(n=3, inputs=None):
    """Median wall-clock seconds of one full crossing (2731 samples, dt = 1 ms, 10 m/s)."""
    return float(np.median(crossing_times(n, inputs)))


if __name__ == "__main__":
    import os

    inputs = seed_inputs()
    times = crossing_times(3, inputs)
    s = float(np.median(times))
    n_sys = 2 * (BEAM["n_elements"] + 1) - 2 + 4
    threads = {k: os.environ[k] for k in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS") if k in os.environ}
    print(f"NumPy dense coupled reference ({n_sys} x {n_sys} solve per step, 2730 steps, 2731 samples)")
    print(f"cpus: {os.cpu_count()}, load average: {os.getloadavg()[0]:.2f}, BLAS thread env: {threads or 'unset'}")
    print("runs (s): " + ", ".join(f"{x:.3f}" for x in times))
    print(f"seconds per crossing (median of 3): {s:.4f}")
    print(f"crossings per second: {1.0 / s:.3f}")
