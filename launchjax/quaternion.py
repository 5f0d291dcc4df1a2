"""Attitude quaternions: algebra, rotation matrices, Euler angles and kinematics.

Conventions (DESIGN.md section 2):

- Hamilton quaternions, scalar first: ``q = [q0, q1, q2, q3] = [q0, u]``, unit norm.
  ``p (x) q = [p0 q0 - p.u q.u, p0 q_u + q0 p_u + p_u x q_u]``.
- ``q_rb`` rotates body-expressed vectors into the reference frame r (e.g. ``q_ib``, body ->
  ECI): ``[0, v_r] = q (x) [0, v_b] (x) q*``, and ``C_rb = dcm_from_quat(q_rb)`` with
  ``v_r = C_rb @ v_b``::

      C = (q0^2 - u.u) I + 2 u u^T + 2 q0 [u x]

  Composition: ``q_ac = q_ab (x) q_bc`` and ``C_ac = C_ab C_bc``.
- Euler 3-2-1 (yaw psi, pitch theta, roll phi) of the body with respect to r:
  ``C_rb = R3(psi)^T R2(theta)^T R1(phi)^T`` with the passive elementary rotations
  ``R3(a) = [[c, s, 0], [-s, c, 0], [0, 0, 1]]`` etc.
- Kinematics, seed eq. (5): ``q_dot = 1/2 q (x) [0, w_b]``, w_b the angular velocity of the
  body relative to r, in body axes [rad/s].

Every function is vectorised over leading (batch, time) axes with ``jnp.vectorize`` (each
kernel is wrapped in ``jax.jit``, so eager calls compile once per shape and an outer ``jit``
inlines it) and is safe under ``jit``, ``vmap`` and ``grad``. The algebra (`qmul`, `qrotate`,
`dcm_from_quat`) does not normalise: for a non-unit q the rotation is scaled by |q|^2. Angles
are in radians.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from jaxtyping import Array, ArrayLike, Float

from launchjax.numerics import check_shape, safe_atan2, safe_norm, safe_normalize

__all__ = [
    "qmul",
    "qconj",
    "qnormalize",
    "qrotate",
    "qrotate_inverse",
    "dcm_from_quat",
    "quat_from_dcm",
    "quat_from_euler321",
    "euler321_from_quat",
    "quat_derivative",
    "quat_from_axis_angle",
    "quat_from_rotation_vector",
    "axis_angle_from_quat",
    "quat_error",
    "dcm_error",
]

Quat = Float[Array, "... 4"]
Mat33 = Float[Array, "... 3 3"]
Mat33Like = Float[ArrayLike, "... 3 3"]
Vec3 = Float[Array, "... 3"]
Vec3Like = Float[ArrayLike, "... 3"]
QuatLike = Float[ArrayLike, "... 4"]

_GIMBAL_LOCK_COS = 1e-12
"""|cos(theta)| below which `euler321_from_quat` treats the attitude as exactly gimbal-locked."""
_SMALL_ANGLE_SIN = 1e-4
"""|sin(angle/2)| below which the rotation-vector maps use their Taylor series."""


def _f(x) -> Array:
    return jnp.asarray(x, dtype=float)


def _cross(a: Array, b: Array) -> Array:
    return jnp.stack(
        [
            a[1] * b[2] - a[2] * b[1],
            a[2] * b[0] - a[0] * b[2],
            a[0] * b[1] - a[1] * b[0],
        ]
    )


# --- Algebra -------------------------------------------------------------------------------


def _qmul(p: Array, q: Array) -> Array:
    p0, pu, q0, qu = p[0], p[1:], q[0], q[1:]
    return jnp.concatenate(
        [jnp.array([p0 * q0 - jnp.dot(pu, qu)]), p0 * qu + q0 * pu + _cross(pu, qu)]
    )


_qmul_v = jax.jit(jnp.vectorize(_qmul, signature="(4),(4)->(4)"))


def qmul(p: QuatLike, q: QuatLike) -> Quat:
    """Hamilton product p (x) q (scalar first); leading axes broadcast."""
    check_shape("p", p, (4,))
    check_shape("q", q, (4,))
    return _qmul_v(_f(p), _f(q))


def qconj(q: QuatLike) -> Quat:
    """Conjugate q* = [q0, -u] (the inverse rotation for a unit q)."""
    check_shape("q", q, (4,))
    q = _f(q)
    return q * jnp.array([1.0, -1.0, -1.0, -1.0])


def qnormalize(q: QuatLike) -> Quat:
    """q / |q|; the zero quaternion maps to zero with a zero gradient (never NaN)."""
    check_shape("q", q, (4,))
    return safe_normalize(_f(q), axis=-1)


def _qrotate(q: Array, v: Array) -> Array:
    # Vector part of q (x) [0, v] (x) q*, exact for any q (scaled by |q|^2).
    q0, u = q[0], q[1:]
    return (q0 * q0 - jnp.dot(u, u)) * v + 2.0 * jnp.dot(u, v) * u + 2.0 * q0 * _cross(u, v)


_qrotate_v = jax.jit(jnp.vectorize(_qrotate, signature="(4),(3)->(3)"))


def qrotate(q: QuatLike, v: Vec3Like) -> Vec3:
    """Rotate v by q: vector part of q (x) [0, v] (x) q*, i.e. v_r = C_rb v_b for q = q_rb."""
    check_shape("q", q, (4,))
    check_shape("v", v, (3,))
    return _qrotate_v(_f(q), _f(v))


def qrotate_inverse(q: QuatLike, v: Vec3Like) -> Vec3:
    """Rotate v by q*: vector part of q* (x) [0, v] (x) q, i.e. v_b = C_rb^T v_r for q = q_rb."""
    return qrotate(qconj(q), v)


# --- Rotation matrices ---------------------------------------------------------------------


def _dcm(q: Array) -> Array:
    q0, q1, q2, q3 = q[0], q[1], q[2], q[3]
    return jnp.array(
        [
            [
                q0 * q0 + q1 * q1 - q2 * q2 - q3 * q3,
                2 * (q1 * q2 - q0 * q3),
                2 * (q1 * q3 + q0 * q2),
            ],
            [
                2 * (q1 * q2 + q0 * q3),
                q0 * q0 - q1 * q1 + q2 * q2 - q3 * q3,
                2 * (q2 * q3 - q0 * q1),
            ],
            [
                2 * (q1 * q3 - q0 * q2),
                2 * (q2 * q3 + q0 * q1),
                q0 * q0 - q1 * q1 - q2 * q2 + q3 * q3,
            ],
        ]
    )


_dcm_v = jax.jit(jnp.vectorize(_dcm, signature="(4)->(3,3)"))


def dcm_from_quat(q: QuatLike) -> Mat33:
    """C = (q0^2 - u.u) I + 2 u u^T + 2 q0 [u x], so that v_r = C @ v_b for q = q_rb."""
    check_shape("q", q, (4,))
    return _dcm_v(_f(q))


def _quat_from_dcm(c: Array) -> Array:
    tr = c[0, 0] + c[1, 1] + c[2, 2]
    # 4 q_k^2 for k = 0..3; the largest is >= 1 for a rotation matrix.
    d = jnp.stack(
        [1.0 + tr, 1.0 + 2 * c[0, 0] - tr, 1.0 + 2 * c[1, 1] - tr, 1.0 + 2 * c[2, 2] - tr]
    )
    s = jnp.sqrt(jnp.maximum(d, 1e-12))  # = 2 |q_k|; the clamp keeps unused branches finite
    w1, w2, w3 = c[2, 1] - c[1, 2], c[0, 2] - c[2, 0], c[1, 0] - c[0, 1]  # 4 q0 q_{1,2,3}
    s12, s13, s23 = c[0, 1] + c[1, 0], c[0, 2] + c[2, 0], c[1, 2] + c[2, 1]  # 4 q_j q_k
    candidates = jnp.stack(
        [
            jnp.stack([s[0] * s[0], w1, w2, w3]) / (2.0 * s[0]),
            jnp.stack([w1, s[1] * s[1], s12, s13]) / (2.0 * s[1]),
            jnp.stack([w2, s12, s[2] * s[2], s23]) / (2.0 * s[2]),
            jnp.stack([w3, s13, s23, s[3] * s[3]]) / (2.0 * s[3]),
        ]
    )
    q = candidates[jnp.argmax(d)]
    q = jnp.where(q[0] < 0, -q, q)
    return safe_normalize(q)


_quat_from_dcm_v = jax.jit(jnp.vectorize(_quat_from_dcm, signature="(3,3)->(4)"))


def quat_from_dcm(c: Mat33Like) -> Quat:
    """Unit quaternion of a rotation matrix C (v_r = C v_b), by Shepperd's method.

    Of the four expressions 4 q_k^2 (1 + tr C, 1 + 2 C_kk - tr C) the largest is used for the
    square root and the others follow from the off-diagonal sums and differences, so the
    result is accurate for every rotation (including 180 degrees). The sign is fixed to
    q0 >= 0, and the result is normalised (a slightly non-orthogonal C is tolerated).
    """
    check_shape("c", c, (3, 3))
    return _quat_from_dcm_v(_f(c))


# --- Euler angles 3-2-1 ---------------------------------------------------------------------


def _quat_from_euler321(psi, theta, phi):
    cy, sy = jnp.cos(0.5 * psi), jnp.sin(0.5 * psi)
    cp, sp = jnp.cos(0.5 * theta), jnp.sin(0.5 * theta)
    cr, sr = jnp.cos(0.5 * phi), jnp.sin(0.5 * phi)
    return jnp.stack(
        [
            cy * cp * cr + sy * sp * sr,
            cy * cp * sr - sy * sp * cr,
            cy * sp * cr + sy * cp * sr,
            sy * cp * cr - cy * sp * sr,
        ]
    )


_quat_from_euler321_v = jax.jit(jnp.vectorize(_quat_from_euler321, signature="(),(),()->(4)"))


def quat_from_euler321(psi: ArrayLike, theta: ArrayLike, phi: ArrayLike) -> Quat:
    """q_rb of the 3-2-1 Euler angles: q_z(psi) (x) q_y(theta) (x) q_x(phi).

    Equivalent to C_rb = R3(psi)^T R2(theta)^T R1(phi)^T. Angles [rad] broadcast together.
    """
    return _quat_from_euler321_v(_f(psi), _f(theta), _f(phi))


def _euler321(q: Array):
    c = _dcm(q)
    # Seed eq. (6)-(8). theta: atan2 form of asin(-C20) (equal for a unit q; never NaN,
    # accurate and finite-gradient near +-90 deg where asin is not).
    cos_theta = safe_norm(jnp.stack([c[2, 1], c[2, 2]]))
    theta = safe_atan2(-c[2, 0], cos_theta)
    locked = cos_theta <= _GIMBAL_LOCK_COS * jnp.dot(q, q)
    phi = jnp.where(
        locked, 0.0, safe_atan2(jnp.where(locked, 0.0, c[2, 1]), jnp.where(locked, 1.0, c[2, 2]))
    )
    # psi given phi, from the second column of C R1(phi): [-sin psi, cos psi, 0] |q|^2. Equal
    # to atan2(C10, C00) away from gimbal lock, and it keeps C exact when phi is ill-defined.
    sr, cr = jnp.sin(phi), jnp.cos(phi)
    psi = safe_atan2(sr * c[0, 2] - cr * c[0, 1], cr * c[1, 1] - sr * c[1, 2])
    return psi, theta, phi


_euler321_v = jax.jit(jnp.vectorize(_euler321, signature="(4)->(),(),()"))


def euler321_from_quat(q: QuatLike) -> tuple[Array, Array, Array]:
    """3-2-1 Euler angles (psi, theta, phi) [rad] of q_rb, seed eqs. (6)-(8).

    psi = atan2(2 (q1 q2 + q0 q3), q0^2 + q1^2 - q2^2 - q3^2)      in (-pi, pi]
    theta = asin(-2 (q1 q3 - q0 q2))                                in [-pi/2, pi/2]
    phi = atan2(2 (q2 q3 + q0 q1), q0^2 - q1^2 - q2^2 + q3^2)      in (-pi, pi]

    Implementation, equal to these for a unit q away from theta = +-90 deg and defined at it:
    theta = atan2(-C20, sqrt(C21^2 + C22^2)) (the asin argument can never leave [-1, 1]);
    phi as above; psi = atan2(sin phi C02 - cos phi C01, cos phi C11 - sin phi C12), which
    reproduces C exactly even where phi is ill-conditioned. At gimbal lock (|cos theta| <=
    1e-12) phi = 0 and the whole rotation about the vertical is put in psi (psi = psi - phi at
    theta = +90 deg, psi + phi at -90 deg). Values and gradients are finite everywhere
    (gradients grow like 1/cos theta next to the lock, as the angles themselves do).
    """
    check_shape("q", q, (4,))
    return _euler321_v(_f(q))


# --- Kinematics and rotation vectors --------------------------------------------------------


def _quat_derivative(q, w, gain):
    qw = _qmul(q, jnp.concatenate([jnp.zeros(1), w]))
    return 0.5 * qw + gain * (1.0 - jnp.dot(q, q)) * q


_quat_derivative_v = jax.jit(jnp.vectorize(_quat_derivative, signature="(4),(3),()->(4)"))


def quat_derivative(q: QuatLike, w_b: Vec3Like, gain: ArrayLike = 1.0) -> Quat:
    """Quaternion kinematics with norm stabilisation: q_dot = 1/2 q (x) [0, w_b] + k (1 - |q|^2) q.

    The first term is seed eq. (5). The second leaves the attitude unchanged and, since
    q . (q (x) [0, w]) = 0, gives d|q|^2/dt = 2 k (1 - |q|^2) |q|^2: a norm error decays as
    exp(-2 k t) and a unit q is an exact fixed point. The default k = 1 /s corrects drift
    within seconds without adding stiffness (its eigenvalue -2k is far slower than the
    vehicle's rotational dynamics, so it does not limit an adaptive step size).

    Args:
        q: attitude quaternion q_rb, shape (..., 4).
        w_b: angular velocity of the body relative to r, in body axes [rad/s], shape (..., 3).
        gain: stabilisation gain k [1/s], >= 0.

    Returns:
        dq/dt [1/s], shape (..., 4).
    """
    check_shape("q", q, (4,))
    check_shape("w_b", w_b, (3,))
    return _quat_derivative_v(_f(q), _f(w_b), _f(gain))


def _quat_from_rotation_vector(rv):
    s2 = jnp.dot(rv, rv)
    small = s2 < (2.0 * _SMALL_ANGLE_SIN) ** 2
    angle = jnp.sqrt(jnp.where(small, 1.0, s2))
    half = 0.5 * angle
    # sin(angle/2)/angle and its series 1/2 - angle^2/48 + angle^4/3840.
    k = jnp.where(small, 0.5 - s2 / 48.0 + s2 * s2 / 3840.0, jnp.sin(half) / angle)
    c = jnp.where(small, 1.0 - s2 / 8.0 + s2 * s2 / 384.0, jnp.cos(half))
    return jnp.concatenate([c[None], k * rv])


_quat_from_rotation_vector_v = jax.jit(
    jnp.vectorize(_quat_from_rotation_vector, signature="(3)->(4)")
)


def quat_from_rotation_vector(rv: Vec3Like) -> Quat:
    """Quaternion exponential exp([0, rv/2]) = [cos(|rv|/2), sin(|rv|/2) rv/|rv|].

    The rotation by angle |rv| [rad] about rv / |rv|; smooth (series) at rv = 0.
    """
    check_shape("rv", rv, (3,))
    return _quat_from_rotation_vector_v(_f(rv))


def quat_from_axis_angle(axis: Vec3Like, angle: ArrayLike) -> Quat:
    """Rotation by `angle` [rad] about `axis` (normalised here; a zero axis gives identity).

    q = [cos(angle/2), sin(angle/2) n], n = axis / |axis|.
    """
    check_shape("axis", axis, (3,))
    n = safe_normalize(_f(axis), axis=-1)
    half = 0.5 * _f(angle)[..., None]
    batch = jnp.broadcast_shapes(half.shape[:-1], n.shape[:-1])
    c = jnp.broadcast_to(jnp.cos(half), batch + (1,))
    return jnp.concatenate([c, jnp.broadcast_to(jnp.sin(half) * n, batch + (3,))], axis=-1)


def _rotation_vector(q):
    q = jnp.where(q[0] < 0, -q, q)  # shortest path: angle in [0, pi]
    q0, u = q[0], q[1:]
    s2 = jnp.dot(u, u)
    small = s2 < _SMALL_ANGLE_SIN**2 * jnp.dot(q, q)
    s = jnp.sqrt(jnp.where(small, 1.0, s2))
    q0s = jnp.where(small, q0, 1.0)
    # angle / sin(angle/2) = 2 atan2(s, q0) / s, and its series 2/q0 (1 - t/3 + t^2/5), t = s2/q0^2.
    t = s2 / (q0s * q0s)
    k = jnp.where(small, 2.0 / q0s * (1.0 - t / 3.0 + t * t / 5.0), 2.0 * jnp.arctan2(s, q0) / s)
    return k * u


_rotation_vector_v = jax.jit(jnp.vectorize(_rotation_vector, signature="(4)->(3)"))


def axis_angle_from_quat(q: QuatLike) -> Vec3:
    """Rotation vector angle * axis [rad] of q (the quaternion logarithm times 2).

    Shortest path: q and -q give the same result, with angle in [0, pi]. Scale-invariant in q,
    and smooth at the identity (returns 0 there, with gradient 2/q0 I).
    """
    check_shape("q", q, (4,))
    return _rotation_vector_v(_f(q))


def _quat_error(q_cmd, q):
    dq = _qmul(q_cmd * jnp.array([1.0, -1.0, -1.0, -1.0]), q)
    return 2.0 * jnp.where(dq[0] < 0, -1.0, 1.0) * dq[1:]


_quat_error_v = jax.jit(jnp.vectorize(_quat_error, signature="(4),(4)->(3)"))


def quat_error(q_cmd: QuatLike, q: QuatLike) -> Vec3:
    """Small-angle attitude error 2 sign(dq0) dq_vec of dq = q_cmd* (x) q [rad].

    dq = q_{cmd,b} is the rotation from the commanded to the actual body attitude, in body
    (= commanded, to first order) axes. The result equals 2 sin(angle/2) axis of the shortest
    rotation (q and -q give the same error), i.e. the rotation vector to first order; it is 0
    when q = +-q_cmd. For the exact rotation vector use `axis_angle_from_quat(dq)`.
    """
    check_shape("q_cmd", q_cmd, (4,))
    check_shape("q", q, (4,))
    return _quat_error_v(_f(q_cmd), _f(q))


_DCM_ERROR_FLOOR = 1e-12
"""1 + tr(C_cmd^T C) below which `dcm_error` is taken as exactly 180 degrees (its axis then
undefined): within ~1e-6 rad of it."""


def _dcm_error(c_cmd, c):
    r = c_cmd.T @ c
    vee = jnp.stack([r[2, 1] - r[1, 2], r[0, 2] - r[2, 0], r[1, 0] - r[0, 1]])
    return vee / jnp.sqrt(jnp.maximum(1.0 + r[0, 0] + r[1, 1] + r[2, 2], _DCM_ERROR_FLOOR))


_dcm_error_v = jax.jit(jnp.vectorize(_dcm_error, signature="(3,3),(3,3)->(3)"))


def dcm_error(c_cmd: Mat33Like, c: Mat33Like) -> Vec3:
    """`quat_error` of the attitudes C_cmd and C (v_r = C v_b), from the matrices [rad].

    With R = C_cmd^T C, the rotation from the commanded to the actual body attitude, the
    error 2 sign(dq0) dq_vec is (R - R^T)^v / sqrt(1 + tr R): Shepperd's first branch,
    exact for every rotation short of 180 degrees: one square root and one division, against
    `quat_from_dcm`'s five of each, its branch choice and a quaternion product (a control
    law's commanded attitude is a matrix: the Falcon 9 vector field took 0.64 against 0.72 us
    per evaluation through `quat_from_dcm` and `quat_error`, 2-core VM, 2026-12-18). The
    two agree to 5e-16 for small errors and to 1e-10 for random rotations. Within ~1e-6 rad
    of 180 degrees, where the error's axis is undefined, it falls to 0 (`quat_error` returns
    a length-2 vector of either sign there); finite, with finite gradients, everywhere.
    """
    check_shape("c_cmd", c_cmd, (3, 3))
    check_shape("c", c, (3, 3))
    return _dcm_error_v(_f(c_cmd), _f(c))
