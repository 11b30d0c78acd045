"""Vehicle models: moving forces, sprung mass, quarter car, half car, full car, generic.

Every vehicle reduces to a ``LinearVehicle``: mass, damping and
stiffness matrices of the vehicle on its suspension (tyres removed), a
contact matrix ``L`` (n_axles, n_dof) that gives the displacement of the top
of each tyre, the tyre spring/damper per axle and the axle offsets behind the
first axle. Vehicle DOFs are measured from static equilibrium, up positive,
pitch positive when the front rises; accelerations are absolute and exclude
gravity. The first axle is the front one.
"""

from __future__ import annotations

import abc
import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float

from . import _validate as v

_pos = v.check_positive
_nonneg = v.check_nonnegative


def _register(cls=None, *, static=()):
    def wrap(c):
        c = dataclasses.dataclass(frozen=True)(c)
        names = [f.name for f in dataclasses.fields(c)]
        return jax.tree_util.register_dataclass(
            c, data_fields=[n for n in names if n not in static], meta_fields=[n for n in names if n in static]
        )

    return wrap if cls is None else wrap(cls)


class Vehicle(abc.ABC):
    """What ``vbijax.simulate`` needs of a vehicle; every vehicle model derives from it.

    ``dof_names``: names of the vehicle's DOFs (empty for moving forces);
    ``offsets()`` (n_axles,) m behind the first axle, concrete inside a
    ``jit`` where the inputs are; ``as_linear()`` the equivalent
    ``LinearVehicle``; ``static_axle_loads()`` (n_axles,) N on flat rigid
    ground, compression positive.
    """

    dof_names: tuple[str, ...] = ()

    @abc.abstractmethod
    def offsets(self) -> Float[ArrayLike, " n_axles"] | tuple[float, ...]:
        """(n_axles,) axle offsets behind the first axle, m."""

    @abc.abstractmethod
    def as_linear(self) -> "LinearVehicle":
        """The same vehicle as mass, damping, stiffness and contact matrices."""

    @abc.abstractmethod
    def static_axle_loads(self, gravity: float = 9.81) -> Float[Array, " n_axles"]:
        """(n_axles,) static tyre forces, N, compression positive."""

    def lateral(self) -> Float[Array, " n_axles"]:
        """(n_axles,) m: each contact's offset across the road from the vehicle's centre line, left
        positive; zero for the in-plane vehicles. On a ``Beam`` every contact rides the beam's line
        and these play no part."""
        return self.as_linear().lateral()


@_register(static=("dof_names",))
class LinearVehicle(Vehicle):
    """Generic linear multibody vehicle (3- to 5-axle trucks and beyond).

    ``mass``, ``damping``, ``stiffness``: (n, n) matrices of the vehicle on its
    suspension with the tyres removed (kg, N·s/m, N/m; rotational DOFs in
    kg·m², N·m·s/rad, N·m/rad). ``contact_matrix`` (n_axles, n): row j maps
    the DOFs to the vertical displacement of the top of tyre j.
    ``tyre_stiffness``/``tyre_damping`` (n_axles,) N/m, N·s/m.
    ``axle_offsets`` (n_axles,) m behind the first axle (first entry 0);
    ``lateral_offsets`` (n_axles,) m across, left positive (``None``: all 0),
    for vehicles with two wheels per axle.
    """

    mass: Float[ArrayLike, "n_vehicle_dof n_vehicle_dof"]
    damping: Float[ArrayLike, "n_vehicle_dof n_vehicle_dof"]
    stiffness: Float[ArrayLike, "n_vehicle_dof n_vehicle_dof"]
    contact_matrix: Float[ArrayLike, "n_axles n_vehicle_dof"]
    tyre_stiffness: Float[ArrayLike, " n_axles"]
    tyre_damping: Float[ArrayLike, " n_axles"]
    axle_offsets: Float[ArrayLike, " n_axles"]
    dof_names: tuple[str, ...] = ()
    lateral_offsets: Float[ArrayLike, " n_axles"] | None = None

    def __post_init__(self):
        fields = [getattr(self, f.name) for f in dataclasses.fields(self) if f.name != "dof_names"]
        if not all(v.is_numeric(a) for a in fields if a is not None):
            return  # JAX's placeholder leaves (see vbijax._validate.validate_fields)
        n = jnp.shape(self.mass)[0] if jnp.ndim(self.mass) == 2 else -1
        if jnp.shape(self.mass) != (n, n) or n < 0:
            raise ValueError(f"LinearVehicle.mass: must be a square (n, n) matrix, got shape {jnp.shape(self.mass)}")
        v.check_shape("LinearVehicle.damping", self.damping, (n, n))
        v.check_shape("LinearVehicle.stiffness", self.stiffness, (n, n))
        na = jnp.shape(self.tyre_stiffness)[0] if jnp.ndim(self.tyre_stiffness) == 1 else 0
        if na < 1:
            raise ValueError("LinearVehicle.tyre_stiffness: must be a 1-D array with one entry per axle")
        v.check_shape("LinearVehicle.contact_matrix", self.contact_matrix, (na, n))
        v.check_shape("LinearVehicle.tyre_damping", self.tyre_damping, (na,))
        v.check_shape("LinearVehicle.axle_offsets", self.axle_offsets, (na,))
        if self.lateral_offsets is not None:
            v.check_shape("LinearVehicle.lateral_offsets", self.lateral_offsets, (na,))
            v.check_finite("LinearVehicle.lateral_offsets", self.lateral_offsets)
        if self.dof_names and len(self.dof_names) != n:
            raise ValueError(f"LinearVehicle.dof_names: need {n} names, got {len(self.dof_names)}")
        v.check_finite("LinearVehicle.mass", self.mass)
        v.check_finite("LinearVehicle.damping", self.damping)
        v.check_finite("LinearVehicle.stiffness", self.stiffness)
        v.check_finite("LinearVehicle.contact_matrix", self.contact_matrix)
        if n and v.is_concrete(self.mass):
            m = np.asarray(self.mass, float)
            if not np.allclose(m, m.T) or np.linalg.eigvalsh(0.5 * (m + m.T)).min() <= 0:
                raise ValueError("LinearVehicle.mass: must be symmetric positive definite")
        _pos("LinearVehicle.tyre_stiffness", self.tyre_stiffness)
        _nonneg("LinearVehicle.tyre_damping", self.tyre_damping)
        _nonneg("LinearVehicle.axle_offsets", self.axle_offsets)

    @property
    def n_dof(self) -> int:
        return int(jnp.shape(self.mass)[0])

    @property
    def n_axles(self) -> int:
        return int(jnp.shape(self.tyre_stiffness)[0])

    def as_linear(self) -> "LinearVehicle":
        return self

    def lateral(self) -> Float[Array, " n_axles"]:
        if self.lateral_offsets is None:
            return jnp.zeros(self.n_axles)
        return v.as_float(self.lateral_offsets)

    def offsets(self) -> Float[ArrayLike, " n_axles"]:
        """Axle offsets behind the first axle (m), built without JAX ops so they stay
        concrete inside a user's ``jit`` (they fix the run length)."""
        return self.axle_offsets

    def rigid_translation(self) -> Float[Array, " n_vehicle_dof"]:
        """DOF pattern of a unit rigid vertical translation (every tyre top up 1 m).

        The solution of ``K t = 0, L t = 1`` for a vehicle whose rigid-body
        modes are all held by its tyres; computed as
        ``(K + Lᵀ k_t L) t = Lᵀ k_t``, which has that solution and is well
        conditioned.
        """
        return jnp.linalg.solve(self.rigid_ground_stiffness(), self.contact_matrix.T @ self.tyre_stiffness)

    def rigid_ground_stiffness(self) -> Float[Array, "n_vehicle_dof n_vehicle_dof"]:
        """Stiffness with the tyres on rigid ground: ``K + Lᵀ diag(k_t) L``."""
        lmat = self.contact_matrix
        return self.stiffness + lmat.T @ (self.tyre_stiffness[:, None] * lmat)

    def static_axle_loads(self, gravity: float = 9.81) -> Float[Array, " n_axles"]:
        """Static tyre forces (N, compression positive) on flat rigid ground."""
        fg = gravity * (self.mass @ self.rigid_translation())
        y = jnp.linalg.solve(self.rigid_ground_stiffness(), -fg)
        return -self.tyre_stiffness * (self.contact_matrix @ y)

    def natural_frequencies(self) -> Float[Array, " n_vehicle_dof"]:
        """Undamped natural frequencies on rigid ground, Hz, ascending."""
        chol = jnp.linalg.cholesky(self.mass)
        a = jax.scipy.linalg.solve_triangular(chol, self.rigid_ground_stiffness(), lower=True)
        a = jax.scipy.linalg.solve_triangular(chol, a.T, lower=True)
        w2 = jnp.linalg.eigvalsh(0.5 * (a + a.T))
        return jnp.sqrt(jnp.maximum(w2, 0.0)) / (2.0 * math.pi)


@_register(static=())
class MovingForce(Vehicle):
    """Constant vertical forces (N, downward positive) moving with the vehicle.

    ``force``: scalar or (n_axles,); ``axle_offsets``: m behind the first force.
    No vehicle DOFs: the forces do not interact with the bridge (Frýba 1972).
    """

    force: Float[ArrayLike, ""] | Float[ArrayLike, " n_axles"]
    axle_offsets: Float[ArrayLike, ""] | Float[ArrayLike, " n_axles"] = 0.0

    def __post_init__(self):
        v.validate_fields(self, {"force": _pos, "axle_offsets": _nonneg})

    dof_names = ()

    @property
    def n_axles(self) -> int:
        return max(int(jnp.size(self.force)), int(jnp.size(self.axle_offsets)))

    def forces(self) -> Float[Array, " n_axles"]:
        return jnp.broadcast_to(v.as_float(self.force), (self.n_axles,))

    def offsets(self) -> Float[ArrayLike, " n_axles"]:
        return np.broadcast_to(self.axle_offsets, (self.n_axles,)) if v.is_concrete(self.axle_offsets) \
            else self.axle_offsets

    def as_linear(self) -> LinearVehicle:
        n = self.n_axles
        return LinearVehicle(
            jnp.zeros((0, 0)), jnp.zeros((0, 0)), jnp.zeros((0, 0)), jnp.zeros((n, 0)),
            jnp.ones(n), jnp.zeros(n), jnp.broadcast_to(v.as_float(self.axle_offsets), (n,)), (),
        )

    def static_axle_loads(self, gravity: float = 9.81) -> Float[Array, " n_axles"]:
        return self.forces()


@_register(static=())
class SprungMass(Vehicle):
    """Yang, Lin & Yau (2004) sprung mass: a mass on a spring (and damper) that
    rests directly on the contact point, no unsprung mass. One DOF ("body").

    ``mass`` kg, ``stiffness`` N/m, ``damping`` N·s/m.
    """

    mass: Float[ArrayLike, ""]
    stiffness: Float[ArrayLike, ""]
    damping: Float[ArrayLike, ""] = 0.0

    def __post_init__(self):
        v.validate_fields(self, {"mass": _pos, "stiffness": _pos, "damping": _nonneg})

    dof_names = ("body",)
    n_axles = 1

    def offsets(self) -> tuple[float, ...]:
        return (0.0,)

    def as_linear(self) -> LinearVehicle:
        m = v.as_float(self.mass)
        z = jnp.zeros((1, 1), m.dtype)
        return LinearVehicle(
            m.reshape(1, 1), z, z, jnp.ones((1, 1)), v.as_float(self.stiffness).reshape(1),
            v.as_float(self.damping).reshape(1), jnp.zeros(1), self.dof_names,
        )

    def static_axle_loads(self, gravity: float = 9.81) -> Float[Array, " n_axles"]:
        return self.as_linear().static_axle_loads(gravity)

    def natural_frequencies(self) -> Float[Array, " n_vehicle_dof"]:
        return self.as_linear().natural_frequencies()


@_register(static=())
class QuarterCar(Vehicle):
    """Quarter car: body on a suspension spring/damper, axle on a tyre spring/damper.

    DOFs ("body", "axle"). Masses kg, stiffnesses N/m, dampings N·s/m.
    """

    body_mass: Float[ArrayLike, ""]
    axle_mass: Float[ArrayLike, ""]
    suspension_stiffness: Float[ArrayLike, ""]
    tyre_stiffness: Float[ArrayLike, ""]
    suspension_damping: Float[ArrayLike, ""] = 0.0
    tyre_damping: Float[ArrayLike, ""] = 0.0

    def __post_init__(self):
        v.validate_fields(self, {
            "body_mass": _pos, "axle_mass": _pos, "suspension_stiffness": _pos, "tyre_stiffness": _pos,
            "suspension_damping": _nonneg, "tyre_damping": _nonneg,
        })

    dof_names = ("body", "axle")
    n_axles = 1

    def offsets(self) -> tuple[float, ...]:
        return (0.0,)

    def as_linear(self) -> LinearVehicle:
        f = v.as_float
        ks, cs = f(self.suspension_stiffness), f(self.suspension_damping)
        pair = jnp.array([[1.0, -1.0], [-1.0, 1.0]])
        return LinearVehicle(
            jnp.diag(jnp.stack([f(self.body_mass), f(self.axle_mass)])), cs * pair, ks * pair,
            jnp.array([[0.0, 1.0]]), f(self.tyre_stiffness).reshape(1), f(self.tyre_damping).reshape(1),
            jnp.zeros(1), self.dof_names,
        )

    def static_axle_loads(self, gravity: float = 9.81) -> Float[Array, " n_axles"]:
        return self.as_linear().static_axle_loads(gravity)

    def natural_frequencies(self) -> Float[Array, " n_vehicle_dof"]:
        return self.as_linear().natural_frequencies()


def _validate_car(car) -> None:
    """Every field of a car model > 0, its dampers (``*_damping``) ≥ 0."""
    v.validate_fields(car, {f.name: _nonneg if f.name.endswith("_damping") else _pos for f in dataclasses.fields(car)})


@_register(static=())
class HalfCar(Vehicle):
    """Half car (bicycle model, Abuodeh & Redmond's Fig. 8.1): body bounce and pitch, front and rear axles.

    DOFs ("bounce", "pitch", "front_axle", "rear_axle"); pitch positive when
    the front rises. ``front_distance`` a and ``rear_distance`` b (m) from the
    centre of mass to the front and rear axles. Masses kg, ``pitch_inertia``
    kg·m², stiffnesses N/m, dampings N·s/m (all dampers default to 0).
    """

    body_mass: Float[ArrayLike, ""]
    pitch_inertia: Float[ArrayLike, ""]
    front_axle_mass: Float[ArrayLike, ""]
    rear_axle_mass: Float[ArrayLike, ""]
    front_suspension_stiffness: Float[ArrayLike, ""]
    rear_suspension_stiffness: Float[ArrayLike, ""]
    front_tyre_stiffness: Float[ArrayLike, ""]
    rear_tyre_stiffness: Float[ArrayLike, ""]
    front_distance: Float[ArrayLike, ""]
    rear_distance: Float[ArrayLike, ""]
    front_suspension_damping: Float[ArrayLike, ""] = 0.0
    rear_suspension_damping: Float[ArrayLike, ""] = 0.0
    front_tyre_damping: Float[ArrayLike, ""] = 0.0
    rear_tyre_damping: Float[ArrayLike, ""] = 0.0

    def __post_init__(self):
        _validate_car(self)

    dof_names = ("bounce", "pitch", "front_axle", "rear_axle")
    n_axles = 2

    def offsets(self) -> tuple[Float[ArrayLike, ""], Float[ArrayLike, ""]]:
        return (0.0, self.front_distance + self.rear_distance)

    def as_linear(self) -> LinearVehicle:
        f = v.as_float
        a, b = f(self.front_distance), f(self.rear_distance)
        # Suspension j joins body point (bounce + lever·pitch) to its axle DOF.
        zero, one = jnp.zeros_like(a), jnp.ones_like(a)
        front = jnp.stack([one, a, -one, zero])
        rear = jnp.stack([one, -b, zero, -one])

        def pair_matrix(kf, kr):
            return f(kf) * jnp.outer(front, front) + f(kr) * jnp.outer(rear, rear)

        mass = jnp.diag(jnp.stack([f(self.body_mass), f(self.pitch_inertia), f(self.front_axle_mass),
                                   f(self.rear_axle_mass)]))
        return LinearVehicle(
            mass,
            pair_matrix(self.front_suspension_damping, self.rear_suspension_damping),
            pair_matrix(self.front_suspension_stiffness, self.rear_suspension_stiffness),
            jnp.array([[0.0, 0.0, 1.0, 0.0], [0.0, 0.0, 0.0, 1.0]]),
            jnp.stack([f(self.front_tyre_stiffness), f(self.rear_tyre_stiffness)]),
            jnp.stack([f(self.front_tyre_damping), f(self.rear_tyre_damping)]),
            jnp.stack([zero, a + b]),
            self.dof_names,
        )

    def static_axle_loads(self, gravity: float = 9.81) -> Float[Array, " n_axles"]:
        return self.as_linear().static_axle_loads(gravity)

    def natural_frequencies(self) -> Float[Array, " n_vehicle_dof"]:
        return self.as_linear().natural_frequencies()

@_register(static=())
class FullCar(Vehicle):
    """Full car: body bounce, pitch and roll, and four unsprung masses (7 DOFs; e.g. Cebon 1999, §3.3).

    DOFs ("bounce", "pitch", "roll", "front_left_axle", "front_right_axle",
    "rear_left_axle", "rear_right_axle"); pitch positive when the front
    rises, roll positive when the left side rises (right-handed about the
    direction of travel, y to the left). The body point above wheel c at
    (x_c, y_c) from the centre of mass moves by ``bounce + x_c·pitch +
    y_c·roll``, with x_c = a (front) or −b (rear) and y_c = ±track_width/2.
    Per-wheel fields: ``front_``/``rear_`` axle (unsprung) mass (kg),
    suspension and tyre stiffness (N/m) and damping (N·s/m, default 0);
    ``roll_inertia`` (kg·m²). Wheels in the order FL, FR, RL, RR.
    """

    body_mass: Float[ArrayLike, ""]
    pitch_inertia: Float[ArrayLike, ""]
    roll_inertia: Float[ArrayLike, ""]
    front_axle_mass: Float[ArrayLike, ""]
    rear_axle_mass: Float[ArrayLike, ""]
    front_suspension_stiffness: Float[ArrayLike, ""]
    rear_suspension_stiffness: Float[ArrayLike, ""]
    front_tyre_stiffness: Float[ArrayLike, ""]
    rear_tyre_stiffness: Float[ArrayLike, ""]
    front_distance: Float[ArrayLike, ""]
    rear_distance: Float[ArrayLike, ""]
    track_width: Float[ArrayLike, ""]
    front_suspension_damping: Float[ArrayLike, ""] = 0.0
    rear_suspension_damping: Float[ArrayLike, ""] = 0.0
    front_tyre_damping: Float[ArrayLike, ""] = 0.0
    rear_tyre_damping: Float[ArrayLike, ""] = 0.0

    def __post_init__(self):
        _validate_car(self)

    dof_names = ("bounce", "pitch", "roll", "front_left_axle", "front_right_axle", "rear_left_axle",
                 "rear_right_axle")
    n_axles = 4

    def offsets(self) -> tuple[Float[ArrayLike, ""], ...]:
        wheelbase = self.front_distance + self.rear_distance
        return (0.0, 0.0, wheelbase, wheelbase)

    def lateral(self) -> Float[Array, " 4"]:
        half = 0.5 * v.as_float(self.track_width)
        return jnp.stack([half, -half, half, -half])

    def as_linear(self) -> LinearVehicle:
        f = v.as_float
        a, b, half = f(self.front_distance), f(self.rear_distance), 0.5 * f(self.track_width)
        zero, one = jnp.zeros_like(a), jnp.ones_like(a)
        corners = [(a, half), (a, -half), (-b, half), (-b, -half)]
        # Suspension c joins the body point above wheel c (bounce + x_c·pitch + y_c·roll) to its axle DOF.
        links = [jnp.stack([one, x, y] + [-one if k == c else zero for k in range(4)])
                 for c, (x, y) in enumerate(corners)]

        def corner_matrix(front, rear):
            return sum(f(k) * jnp.outer(e, e) for k, e in zip((front, front, rear, rear), links))

        mass = jnp.diag(jnp.stack([f(self.body_mass), f(self.pitch_inertia), f(self.roll_inertia),
                                   f(self.front_axle_mass), f(self.front_axle_mass), f(self.rear_axle_mass),
                                   f(self.rear_axle_mass)]))
        return LinearVehicle(
            mass,
            corner_matrix(self.front_suspension_damping, self.rear_suspension_damping),
            corner_matrix(self.front_suspension_stiffness, self.rear_suspension_stiffness),
            jnp.concatenate([jnp.zeros((4, 3)), jnp.eye(4)], axis=1),
            jnp.stack([f(self.front_tyre_stiffness)] * 2 + [f(self.rear_tyre_stiffness)] * 2),
            jnp.stack([f(self.front_tyre_damping)] * 2 + [f(self.rear_tyre_damping)] * 2),
            jnp.stack([zero, zero, a + b, a + b]),
            self.dof_names,
            self.lateral(),
        )

    def static_axle_loads(self, gravity: float = 9.81) -> Float[Array, " n_axles"]:
        return self.as_linear().static_axle_loads(gravity)

    def natural_frequencies(self) -> Float[Array, " n_vehicle_dof"]:
        return self.as_linear().natural_frequencies()


@_register(static=())
class MovingVehicle:
    """A vehicle placed in a traffic event.

    ``start``: position of its first axle at t = 0 (m from the left support;
    negative = on the approach); ``speed`` m/s at t = 0; ``acceleration`` m/s²
    (constant). Position of axle j: ``start − offset_j + speed·t + ½·acceleration·t²``.
    """

    vehicle: Vehicle
    speed: Float[ArrayLike, ""]
    start: Float[ArrayLike, ""] = 0.0
    acceleration: Float[ArrayLike, ""] = 0.0

    def __post_init__(self):
        v.validate_fields(self, {"speed": _pos, "start": v.check_finite, "acceleration": v.check_finite})

    def exit_time(self, length: float) -> float:
        """Time (s) at which its last axle leaves a span of ``length`` m (concrete fields only).

        Raises ``ValueError`` when the vehicle stops before leaving.
        """
        return exit_time(float(length), float(self.start), float(self.speed), float(self.acceleration),
                         np.asarray(self.vehicle.offsets(), float).tolist())

    def axle_range(self, t_end: float) -> tuple[float, float]:
        """Range of x (m) its axles cover over [0, ``t_end``] s: what a road profile must cover."""
        return axle_travel(float(self.start), float(self.speed), float(self.acceleration),
                           np.asarray(self.vehicle.offsets(), float).tolist(), float(t_end))


# ---------------------------------------------------------------- kinematics
# Plain numbers (no arrays, no tracing): shared by simulate, scenario files and
# identification, which must agree on when a run ends and where the axles go.


def exit_time(length: float, start: float, speed: float, acceleration: float, offsets) -> float:
    """Time (s) at which the last axle of a vehicle leaves a span of ``length`` m.

    First axle at ``start`` m at t = 0, moving at ``speed`` m/s with constant
    ``acceleration`` m/s²; ``offsets`` (m) of the axles behind the first.
    Raises ``ValueError`` when the vehicle stops before leaving.
    """
    d = length - start + max(offsets)
    if acceleration == 0.0:
        return d / speed
    disc = speed * speed + 2.0 * acceleration * d
    if disc < 0:
        raise ValueError(f"acceleration: the vehicle stops before leaving the bridge "
                         f"(acceleration={acceleration:g} m/s²)")
    return (math.sqrt(disc) - speed) / acceleration


def axle_travel(start: float, speed: float, acceleration: float, offsets, t_end: float) -> tuple[float, float]:
    """Range of x (m) the axles of a vehicle cover over [0, ``t_end``] s (a road must cover it)."""
    te = min(t_end, -speed / acceleration) if acceleration < 0 else t_end
    xf = start + speed * te + 0.5 * acceleration * te * te
    return start - max(offsets), xf - min(offsets)


def step_count(duration: float, dt: float) -> int:
    """Time steps of a run of ``duration`` s at ``dt`` s (at least one; a hair of round-off tolerated)."""
    return max(int(math.ceil(duration / dt - 1e-6)), 1)
