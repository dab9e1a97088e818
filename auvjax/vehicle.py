"""Vehicle parameter pytrees and their validated YAML loading.

Conventions (Fossen 2011): body-fixed frame with x forward, y starboard, z down;
ν = [u, v, w, p, q, r] (m/s, rad/s), η = [x, y, z, φ, θ, ψ] (m, rad),
τ = [X, Y, Z, K, M, N] (N, N·m). The planar model keeps the degrees of freedom
(u, v, r) -> indices ``PLANAR_DOF = (0, 1, 5)``.

A vehicle YAML file (``conf/vehicle/*.yaml``) has this schema::

    name: dagon
    gravity: 9.81                       # m/s^2
    rigid_body:
      mass: 75.0                        # kg
      inertia: [Ixx, Iyy, Izz]          # kg m^2 about the body origin (or 3x3)
      r_g: [x_g, y_g, z_g]              # m, centre of gravity
    buoyancy:
      force: 735.75                     # N (defaults to the weight: neutral)
      r_b: [x_b, y_b, z_b]              # m, centre of buoyancy
    added_mass: [6 numbers] | 6x6       # M_A, kg / kg m / kg m^2
    mass_matrix: 6x6                    # optional: total M, overrides the two above
    damping:
      linear: [6 numbers] | 6x6         # D_lin, N s/m ...
      quadratic: [6 numbers] | 6 x 6x6  # D_i; 6 numbers d_i mean D_i = d_i e_i e_i^T
    thrusters:
      - {name: th1, position: [x, y, z], direction: [1, 0, 0],
         k_quad: 0.05, k_lin: 0.0, command_limit: 13.0,
         k_quad_reverse: 0.04, k_lin_reverse: 0.0}   # optional: thrust for n < 0

Everything is SI. Loading rejects physically impossible vehicles (M not symmetric
positive definite, non-dissipative damping, non-positive weight, ...) with a
:class:`~auvjax.errors.VehicleError` that names the field.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
import yaml
from flax import struct
from jaxtyping import Array, Float

from auvjax.errors import VehicleError
from auvjax.files import write_text_atomic

PLANAR_DOF: tuple[int, int, int] = (0, 1, 5)
DOF_NAMES = ("surge", "sway", "heave", "roll", "pitch", "yaw")


@struct.dataclass
class Thrusters:
    """Thruster model: thrust_j = gain_j (k_quad_j n_j|n_j| + k_lin_j n_j), τ = A thrust.

    A propeller usually gives less thrust backwards than forwards. An asymmetric
    thruster has its own coefficients for negative commands: for n_j < 0,
    thrust_j = gain_j (k_quad_reverse_j n_j|n_j| + k_lin_reverse_j n_j).

    Attributes:
        allocation: (dof, n) allocation matrix A mapping thrusts (N) to τ.
        k_quad: (n,) quadratic coefficient, N per command unit squared.
        k_lin: (n,) linear coefficient, N per command unit.
        gain: (n,) efficiency multiplier, 1 for a healthy thruster, 0 for a broken one.
        command_limit: (n,) magnitude of the largest admissible command.
        k_quad_reverse, k_lin_reverse: (n,) coefficients for negative commands, or None
            (both) for symmetric thrusters.
    """

    allocation: Float[Array, "dof n"]
    k_quad: Float[Array, " n"]
    k_lin: Float[Array, " n"]
    gain: Float[Array, " n"]
    command_limit: Float[Array, " n"]
    k_quad_reverse: Float[Array, " n"] | None = None
    k_lin_reverse: Float[Array, " n"] | None = None

    @property
    def num_thrusters(self) -> int:
        return self.k_quad.shape[-1]

    @property
    def asymmetric(self) -> bool:
        """Whether negative commands have their own coefficients (a static property)."""
        return self.k_quad_reverse is not None


@struct.dataclass
class Vehicle:
    """6-DOF Fossen vehicle parameters.

    Attributes:
        M: (6, 6) total mass matrix M_RB + M_A, symmetric positive definite.
        D: (6, 6, 6) McFarland–Whitcomb quadratic damping; D[i] multiplies |ν_i|.
        D_lin: (6, 6) linear damping.
        W: weight m g, N.
        B: buoyancy, N.
        r_g: (3,) centre of gravity, m.
        r_b: (3,) centre of buoyancy, m.
        thrusters: allocation (6, n) and coefficients.
    """

    M: Float[Array, "6 6"]
    D: Float[Array, "6 6 6"]
    D_lin: Float[Array, "6 6"]
    W: Float[Array, ""]
    B: Float[Array, ""]
    r_g: Float[Array, " 3"]
    r_b: Float[Array, " 3"]
    thrusters: Thrusters
    name: str = struct.field(pytree_node=False, default="vehicle")
    thruster_names: tuple[str, ...] = struct.field(pytree_node=False, default=())


@struct.dataclass
class PlanarVehicle:
    """Planar (surge, sway, yaw) vehicle parameters, derived from a :class:`Vehicle`.

    Attributes:
        M: (3, 3) mass matrix over (u, v, r).
        D: (3, 3, 3) quadratic damping; D[i] multiplies |ν_i| with ν = (u, v, r).
        D_lin: (3, 3) linear damping.
        thrusters: allocation (3, n) onto (X, Y, N).
    """

    M: Float[Array, "3 3"]
    D: Float[Array, "3 3 3"]
    D_lin: Float[Array, "3 3"]
    thrusters: Thrusters
    name: str = struct.field(pytree_node=False, default="vehicle")
    thruster_names: tuple[str, ...] = struct.field(pytree_node=False, default=())


def command_names(vehicle: Vehicle | PlanarVehicle) -> tuple[str, ...]:
    """The vehicle's thruster command names: its thrusters' names, ``th1 … thn`` where the
    vehicle names none. Datasets and logs name their command columns so."""
    return vehicle.thruster_names or tuple(f"th{j + 1}" for j in range(vehicle.thrusters.num_thrusters))


def skew(a: Float[Array, "... 3"]) -> Float[Array, "... 3 3"]:
    """Cross-product matrix S(a), with S(a) b = a × b."""
    a = jnp.asarray(a)
    z = jnp.zeros_like(a[..., 0])
    return jnp.stack(
        [
            jnp.stack([z, -a[..., 2], a[..., 1]], -1),
            jnp.stack([a[..., 2], z, -a[..., 0]], -1),
            jnp.stack([-a[..., 1], a[..., 0], z], -1),
        ],
        -2,
    )


def rigid_body_mass_matrix(
    mass: float, inertia: Float[Array, "3 3"], r_g: Float[Array, " 3"]
) -> Float[Array, "6 6"]:
    """Fossen's M_RB about the body origin (Eq. 3.44), inertia taken about the origin."""
    S = np.asarray(skew(np.asarray(r_g, float)))
    top = np.hstack([mass * np.eye(3), -mass * S])
    bottom = np.hstack([mass * S, np.asarray(inertia, float)])
    return np.vstack([top, bottom])


def allocation_matrix(
    positions: Float[Array, "n 3"], directions: Float[Array, "n 3"]
) -> Float[Array, "6 n"]:
    """Thruster allocation: column j is [e_j; r_j × e_j] for unit direction e_j at r_j (m)."""
    positions = jnp.asarray(positions)
    directions = jnp.asarray(directions)
    directions = directions / jnp.linalg.norm(directions, axis=-1, keepdims=True)
    moments = jnp.cross(positions, directions)
    return jnp.concatenate([directions, moments], axis=-1).T


def to_planar(vehicle: Vehicle) -> PlanarVehicle:
    """Restrict a 6-DOF vehicle to surge, sway and yaw.

    Exact when heave, roll and pitch stay at zero and M does not couple them to the
    planar degrees of freedom; restoring forces vanish in the plane (φ = θ = 0).
    """
    P = jnp.asarray(PLANAR_DOF)
    block = lambda A: A[..., P[:, None], P[None, :]]  # noqa: E731
    t = vehicle.thrusters
    return PlanarVehicle(
        M=block(vehicle.M),
        D=block(vehicle.D[..., P, :, :]),
        D_lin=block(vehicle.D_lin),
        thrusters=t.replace(allocation=t.allocation[..., P, :]),
        name=vehicle.name,
        thruster_names=vehicle.thruster_names,
    )


def planar_inert(planar: PlanarVehicle) -> np.ndarray:
    """(n,) bool: which thrusters of a planar vehicle give no surge, sway or yaw force: a zero
    column of the planar allocation (a vertical thruster; a thruster's coefficients are never
    both zero, :func:`vehicle_from_dict`)."""
    return ~np.any(np.asarray(planar.thrusters.allocation) != 0, axis=-2)


def select_thrusters(planar: PlanarVehicle, index: Sequence[int]) -> PlanarVehicle:
    """The planar vehicle with only the thrusters ``index`` (in that order), and their names."""
    idx = np.asarray(index, int)
    names = command_names(planar)
    return planar.replace(thrusters=jax.tree.map(lambda x: x[..., idx], planar.thrusters),
                          thruster_names=tuple(names[j] for j in idx))


# --------------------------------------------------------------------------- loading


def _array(value: Any, field: str, shapes: Sequence[tuple[int, ...]]) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise VehicleError(f"vehicle field '{field}': expected numbers, got {value!r}") from exc
    if arr.shape not in shapes:
        want = " or ".join(str(s) for s in shapes)
        raise VehicleError(f"vehicle field '{field}': expected shape {want}, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise VehicleError(f"vehicle field '{field}': contains NaN or inf")
    return arr


def _matrix6(value: Any, field: str) -> np.ndarray:
    arr = _array(value, field, [(6,), (6, 6)])
    return np.diag(arr) if arr.ndim == 1 else arr


def _check_psd(A: np.ndarray, field: str, strict: bool) -> None:
    sym = 0.5 * (A + A.T)
    eig = np.linalg.eigvalsh(sym)
    tol = 1e-9 * max(1.0, float(np.abs(A).max()))
    if strict and eig.min() <= tol:
        raise VehicleError(
            f"vehicle field '{field}': must be positive definite (smallest eigenvalue {eig.min():.4g})"
        )
    if not strict and eig.min() < -tol:
        raise VehicleError(
            f"vehicle field '{field}': must be positive semi-definite, i.e. dissipative "
            f"(smallest eigenvalue {eig.min():.4g})"
        )


def validate_mass_matrix(M: np.ndarray, field: str = "mass_matrix") -> None:
    """Raise VehicleError unless M is symmetric positive definite."""
    M = np.asarray(M, float)
    if not np.allclose(M, M.T, rtol=1e-8, atol=1e-9 * max(1.0, np.abs(M).max())):
        raise VehicleError(f"vehicle field '{field}': must be symmetric")
    _check_psd(M, field, strict=True)


THRUSTER_KEYS = ("name", "position", "direction", "k_quad", "k_lin", "k_quad_reverse", "k_lin_reverse",
                 "command_limit")


def _section(value: Any, field: str, known: Sequence[str]) -> dict[str, Any]:
    """A mapping of the schema (None: empty), or a VehicleError naming its unknown keys: a
    misspelt key would otherwise leave its default in place without a word."""
    if value is None:
        return {}
    if not isinstance(value, Mapping):
        raise VehicleError(f"vehicle field '{field}': must be a mapping, got {type(value).__name__}")
    unknown = sorted(set(value) - set(known))
    if unknown:
        raise VehicleError(f"vehicle field '{field}': unknown keys {unknown}; valid keys: {list(known)}")
    return dict(value)


def vehicle_from_dict(cfg: Mapping[str, Any]) -> Vehicle:
    """Build and validate a :class:`Vehicle` from a mapping with the module's YAML schema."""
    if not isinstance(cfg, Mapping):
        raise VehicleError(f"vehicle description must be a mapping, got {type(cfg).__name__}")
    cfg = dict(cfg)
    known = {"name", "gravity", "rigid_body", "buoyancy", "added_mass", "mass_matrix",
             "damping", "thrusters", "notes", "source"}
    unknown = set(cfg) - known
    if unknown:
        raise VehicleError(f"unknown vehicle fields {sorted(unknown)}; valid fields: {sorted(known)}")
    name = str(cfg.get("name", "vehicle"))
    g = float(cfg.get("gravity", 9.81))
    if g <= 0:
        raise VehicleError(f"vehicle field 'gravity': must be positive, got {g}")

    rb = _section(cfg.get("rigid_body"), "rigid_body", ("mass", "inertia", "r_g"))
    if "mass" not in rb:
        raise VehicleError("vehicle field 'rigid_body.mass' is required")
    mass = float(_array(rb["mass"], "rigid_body.mass", [()]))
    if mass <= 0:
        raise VehicleError(f"vehicle field 'rigid_body.mass': must be positive, got {mass}")
    inertia = _array(rb.get("inertia", [1.0, 1.0, 1.0]), "rigid_body.inertia", [(3,), (3, 3)])
    inertia = np.diag(inertia) if inertia.ndim == 1 else inertia
    r_g = _array(rb.get("r_g", [0.0, 0.0, 0.0]), "rigid_body.r_g", [(3,)])

    buoy = _section(cfg.get("buoyancy"), "buoyancy", ("force", "r_b"))
    W = mass * g
    B = float(_array(buoy.get("force", W), "buoyancy.force", [()]))
    if B <= 0:
        raise VehicleError(f"vehicle field 'buoyancy.force': must be positive, got {B}")
    r_b = _array(buoy.get("r_b", [0.0, 0.0, 0.0]), "buoyancy.r_b", [(3,)])

    if cfg.get("mass_matrix") is not None:
        M = _array(cfg["mass_matrix"], "mass_matrix", [(6, 6)])
        field = "mass_matrix"
    else:
        M_A = _matrix6(cfg.get("added_mass", np.zeros(6)), "added_mass")
        M = rigid_body_mass_matrix(mass, inertia, r_g) + M_A
        field = "rigid_body + added_mass"
    validate_mass_matrix(M, field)

    damping = _section(cfg.get("damping"), "damping", ("linear", "quadratic"))
    D_lin = _matrix6(damping.get("linear", np.zeros(6)), "damping.linear")
    _check_psd(D_lin, "damping.linear", strict=False)
    quad = _array(damping.get("quadratic", np.zeros(6)), "damping.quadratic", [(6,), (6, 6, 6)])
    if quad.ndim == 1:
        D = np.zeros((6, 6, 6))
        D[np.arange(6), np.arange(6), np.arange(6)] = quad
    else:
        D = quad
    for i in range(6):
        _check_psd(D[i], f"damping.quadratic[{i}] ({DOF_NAMES[i]})", strict=False)

    thr = cfg.get("thrusters")
    if not thr:
        raise VehicleError("vehicle field 'thrusters': at least one thruster is required")
    thr = [_section(t, f"thrusters[{j}]", THRUSTER_KEYS) for j, t in enumerate(thr)]
    names, pos, dirs, kq, kl, lim, kqr, klr = [], [], [], [], [], [], [], []
    asymmetric = any("k_quad_reverse" in t or "k_lin_reverse" in t for t in thr)
    for j, t in enumerate(thr):
        label = f"thrusters[{j}]"
        names.append(str(t.get("name", f"th{j + 1}")))
        pos.append(_array(t.get("position", [0, 0, 0]), f"{label}.position", [(3,)]))
        d = _array(t.get("direction", [1, 0, 0]), f"{label}.direction", [(3,)])
        if np.linalg.norm(d) < 1e-12:
            raise VehicleError(f"vehicle field '{label}.direction': must be non-zero")
        dirs.append(d)
        kq.append(float(_array(t.get("k_quad", 0.0), f"{label}.k_quad", [()])))
        kl.append(float(_array(t.get("k_lin", 0.0), f"{label}.k_lin", [()])))
        lim.append(float(_array(t.get("command_limit", 1.0), f"{label}.command_limit", [()])))
        # one asymmetric thruster makes all asymmetric; a missing reverse value is the forward one
        kqr.append(float(_array(t.get("k_quad_reverse", kq[-1]), f"{label}.k_quad_reverse", [()])))
        klr.append(float(_array(t.get("k_lin_reverse", kl[-1]), f"{label}.k_lin_reverse", [()])))
        if lim[-1] <= 0:
            raise VehicleError(f"vehicle field '{label}.command_limit': must be positive")
        if kq[-1] == 0.0 and kl[-1] == 0.0:
            raise VehicleError(f"vehicle field '{label}': k_quad and k_lin are both zero")
    if len(set(names)) < len(names):  # they name the datasets' and logs' command columns
        raise VehicleError(f"vehicle field 'thrusters': two thrusters share a name: {names}")
    n = len(names)
    thrusters = Thrusters(
        allocation=allocation_matrix(np.stack(pos), np.stack(dirs)),
        k_quad=jnp.asarray(kq),
        k_lin=jnp.asarray(kl),
        gain=jnp.ones(n),
        command_limit=jnp.asarray(lim),
        k_quad_reverse=jnp.asarray(kqr) if asymmetric else None,
        k_lin_reverse=jnp.asarray(klr) if asymmetric else None,
    )
    return Vehicle(
        M=jnp.asarray(M),
        D=jnp.asarray(D),
        D_lin=jnp.asarray(D_lin),
        W=jnp.asarray(W),
        B=jnp.asarray(B),
        r_g=jnp.asarray(r_g),
        r_b=jnp.asarray(r_b),
        thrusters=thrusters,
        name=name,
        thruster_names=tuple(names),
    )


CONF_DIR = Path(__file__).resolve().parent.parent / "conf"


def load_vehicle(source: str | Path | Mapping[str, Any] = "dagon") -> Vehicle:
    """Load a vehicle from a mapping, a YAML path, or a name in ``conf/vehicle/``."""
    if isinstance(source, Mapping):
        return vehicle_from_dict(source)
    path = Path(source)
    if not path.suffix and not path.exists():
        path = CONF_DIR / "vehicle" / f"{source}.yaml"
    if not path.is_file():
        available = sorted(p.stem for p in (CONF_DIR / "vehicle").glob("*.yaml"))
        raise VehicleError(f"vehicle file not found: {path} (shipped vehicles: {available})")
    try:
        data = yaml.safe_load(path.read_text())
    except yaml.YAMLError as exc:
        raise VehicleError(f"{path}: not valid YAML: {exc}") from exc
    try:
        return vehicle_from_dict(data)
    except VehicleError as exc:
        raise VehicleError(f"{path}: {exc}") from exc


def vehicle_to_dict(vehicle: Vehicle, notes: str | None = None) -> dict[str, Any]:
    """Serialise a vehicle to the YAML schema, with the total mass matrix and full D_i.

    Thruster geometry is written as position/direction recovered from the allocation
    columns (position is the point on the line of action closest to the origin).
    """
    A = np.asarray(vehicle.thrusters.allocation)
    names = command_names(vehicle)
    thrusters = []
    for j in range(A.shape[1]):
        e, m = A[:3, j], A[3:, j]
        # r × e = m with r ⟂ e  =>  r = e × m / |e|^2
        r = np.cross(e, m) / float(e @ e)
        thrusters.append(
            {
                "name": names[j],
                "position": [float(x) for x in r],
                "direction": [float(x) for x in e],
                "k_quad": float(vehicle.thrusters.k_quad[j]),
                "k_lin": float(vehicle.thrusters.k_lin[j]),
                "command_limit": float(vehicle.thrusters.command_limit[j]),
            }
        )
        if vehicle.thrusters.asymmetric:
            thrusters[-1]["k_quad_reverse"] = float(vehicle.thrusters.k_quad_reverse[j])
            thrusters[-1]["k_lin_reverse"] = float(vehicle.thrusters.k_lin_reverse[j])
    W = float(vehicle.W)
    out: dict[str, Any] = {"name": vehicle.name}
    if notes:
        out["notes"] = notes
    out.update(
        {
            "gravity": 9.81,
            "rigid_body": {"mass": W / 9.81, "r_g": [float(x) for x in vehicle.r_g]},
            "buoyancy": {"force": float(vehicle.B), "r_b": [float(x) for x in vehicle.r_b]},
            "mass_matrix": np.asarray(vehicle.M).tolist(),
            "damping": {
                "linear": np.asarray(vehicle.D_lin).tolist(),
                "quadratic": np.asarray(vehicle.D).tolist(),
            },
            "thrusters": thrusters,
        }
    )
    return out


def save_vehicle(vehicle: Vehicle, path: str | Path, notes: str | None = None) -> Path:
    """Write a vehicle as YAML loadable by :func:`load_vehicle`."""
    return write_text_atomic(path, yaml.safe_dump(vehicle_to_dict(vehicle, notes), sort_keys=False))
