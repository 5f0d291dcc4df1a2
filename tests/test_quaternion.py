"""Tests of launchjax.quaternion against closed forms (elementary rotations, exp map)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import launchjax  # noqa: F401  (turns on float64)
from launchjax import quaternion as Q

N = 2000


def _random_quats(n=N, seed=0):
    q = np.random.default_rng(seed).normal(size=(n, 4))
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def _r1(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[1, 0, 0], [0, c, s], [0, -s, c]])


def _r2(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0, -s], [0, 1, 0], [s, 0, c]])


def _r3(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, s, 0], [-s, c, 0], [0, 0, 1]])


def _c_rb(psi, theta, phi):
    return _r3(psi).T @ _r2(theta).T @ _r1(phi).T


def _wrap(a):
    return np.angle(np.exp(1j * np.asarray(a)))


def _canon(q):
    q = np.asarray(q)
    return np.where(q[..., :1] < 0, -q, q)


# --- Algebra ------------------------------------------------------------------------------


def test_product_identity_associativity_conjugate():
    p, q, r = _random_quats(seed=1), _random_quats(seed=2), _random_quats(seed=3)
    e = np.array([1.0, 0, 0, 0])
    np.testing.assert_allclose(Q.qmul(e, q), q, atol=0)
    np.testing.assert_allclose(Q.qmul(q, e), q, atol=0)
    np.testing.assert_allclose(Q.qmul(Q.qmul(p, q), r), Q.qmul(p, Q.qmul(q, r)), atol=1e-15)
    np.testing.assert_allclose(Q.qconj(Q.qmul(p, q)), Q.qmul(Q.qconj(q), Q.qconj(p)), atol=1e-15)
    np.testing.assert_allclose(Q.qmul(q, Q.qconj(q)), np.broadcast_to(e, q.shape), atol=1e-15)
    # Hamilton: i j = k, j k = i, k i = j, i^2 = -1.
    i, j, k = np.eye(4)[1], np.eye(4)[2], np.eye(4)[3]
    np.testing.assert_allclose(Q.qmul(i, j), k)
    np.testing.assert_allclose(Q.qmul(j, k), i)
    np.testing.assert_allclose(Q.qmul(k, i), j)
    np.testing.assert_allclose(Q.qmul(i, i), -e)


def test_qnormalize():
    q = np.random.default_rng(4).normal(size=(50, 4)) * 3
    np.testing.assert_allclose(np.linalg.norm(Q.qnormalize(q), axis=-1), 1.0, atol=1e-15)
    assert np.all(Q.qnormalize(jnp.zeros(4)) == 0)
    assert np.all(np.isfinite(jax.grad(lambda x: jnp.sum(Q.qnormalize(x)))(jnp.zeros(4))))


def test_qrotate_equals_dcm_and_sandwich():
    q = _random_quats(seed=5)
    v = np.random.default_rng(6).normal(size=(N, 3))
    c = np.asarray(Q.dcm_from_quat(q))
    np.testing.assert_allclose(Q.qrotate(q, v), np.einsum("nij,nj->ni", c, v), atol=1e-14)
    np.testing.assert_allclose(Q.qrotate_inverse(q, v), np.einsum("nji,nj->ni", c, v), atol=1e-14)
    v4 = np.concatenate([np.zeros((N, 1)), v], axis=-1)
    sandwich = Q.qmul(Q.qmul(q, v4), Q.qconj(q))
    np.testing.assert_allclose(sandwich[:, 0], 0.0, atol=1e-15)
    np.testing.assert_allclose(sandwich[:, 1:], Q.qrotate(q, v), atol=1e-14)


# --- DCM <-> quaternion -------------------------------------------------------------------


def test_dcm_is_rotation_and_composes():
    p, q = _random_quats(seed=7), _random_quats(seed=8)
    c = np.asarray(Q.dcm_from_quat(q))
    np.testing.assert_allclose(
        c @ np.swapaxes(c, -1, -2), np.broadcast_to(np.eye(3), c.shape), atol=1e-15
    )
    np.testing.assert_allclose(np.linalg.det(c), 1.0, atol=1e-14)
    np.testing.assert_allclose(Q.dcm_from_quat(Q.qmul(p, q)), Q.dcm_from_quat(p) @ c, atol=1e-15)
    # Rotation by +90 deg about z maps body x into reference y.
    qz = Q.quat_from_axis_angle(jnp.array([0.0, 0.0, 1.0]), np.pi / 2)
    np.testing.assert_allclose(Q.qrotate(qz, jnp.array([1.0, 0, 0])), [0, 1, 0], atol=1e-15)


def test_quat_from_dcm_round_trip_random_and_special():
    q = _random_quats(seed=9)
    special = np.array(
        [
            [1, 0, 0, 0],
            [0, 1, 0, 0],
            [0, 0, 1, 0],
            [0, 0, 0, 1],
            [0, 1, 1, 0],
            [0, 0, 1, -1],
            [1, 1e-9, 0, 0],
            [1e-9, 1, 0, 0],
            [1e-9, 0, 0, 1],
            [0.5, 0.5, 0.5, 0.5],
        ],
        dtype=float,
    )
    special /= np.linalg.norm(special, axis=-1, keepdims=True)
    q = np.concatenate([q, special, -special])
    c = Q.dcm_from_quat(q)
    q2 = jax.jit(Q.quat_from_dcm)(c)
    assert np.all(q2[:, 0] >= 0)
    np.testing.assert_allclose(np.linalg.norm(q2, axis=-1), 1.0, atol=1e-15)
    np.testing.assert_allclose(Q.dcm_from_quat(q2), c, atol=2e-15)
    has_q0 = np.abs(q[:, 0]) > 1e-6  # where q0 = 0 both signs are canonical
    np.testing.assert_allclose(q2[has_q0], _canon(q)[has_q0], atol=2e-15)


@pytest.mark.parametrize("dominant", [0, 1, 2, 3])
def test_quat_from_dcm_gradient_every_shepperd_branch(dominant):
    # f(d) = quat_from_dcm(C(q (x) exp(d))) = q (x) exp(d), so df/dd at 0 = 1/2 q (x) [0, e_k].
    q = np.full(4, 0.3)
    q[dominant] = 0.8
    q = jnp.asarray(q / np.linalg.norm(q))

    def f(d):
        return Q.quat_from_dcm(Q.dcm_from_quat(Q.qmul(q, Q.quat_from_rotation_vector(d))))

    jac = jax.jacrev(f)(jnp.zeros(3))
    expected = np.stack([0.5 * Q.qmul(q, jnp.eye(4)[k + 1]) for k in range(3)], axis=-1)
    np.testing.assert_allclose(jac, expected, atol=1e-13)
    q180 = Q.quat_from_axis_angle(jnp.array([1.0, 2.0, 3.0]), np.pi)  # q0 = 0
    g = jax.grad(lambda c: jnp.sum(Q.quat_from_dcm(c) ** 3))(Q.dcm_from_quat(q180))
    g1 = jax.grad(lambda c: jnp.sum(Q.quat_from_dcm(c) ** 3))(jnp.eye(3))
    assert np.all(np.isfinite(g)) and np.all(np.isfinite(g1))


# --- Euler angles 3-2-1 -------------------------------------------------------------------


def _random_euler(n=N, seed=10):
    rng = np.random.default_rng(seed)
    return (
        rng.uniform(-np.pi, np.pi, n),
        rng.uniform(-np.pi / 2, np.pi / 2, n) * 0.999,
        rng.uniform(-np.pi, np.pi, n),
    )


def test_quat_from_euler321_matches_elementary_rotations():
    psi, theta, phi = _random_euler(200)
    c = Q.dcm_from_quat(Q.quat_from_euler321(psi, theta, phi))
    expected = np.stack([_c_rb(*a) for a in zip(psi, theta, phi, strict=True)])
    np.testing.assert_allclose(c, expected, atol=1e-15)


def test_euler321_round_trip_and_seed_equations():
    psi, theta, phi = _random_euler()
    q = Q.quat_from_euler321(psi, theta, phi)
    psi2, theta2, phi2 = jax.jit(Q.euler321_from_quat)(q)
    np.testing.assert_allclose(_wrap(psi2 - psi), 0.0, atol=1e-12)
    np.testing.assert_allclose(theta2, theta, atol=1e-12)
    np.testing.assert_allclose(_wrap(phi2 - phi), 0.0, atol=1e-12)
    # Seed eqs. (6)-(8) literally.
    q0, q1, q2, q3 = np.moveaxis(np.asarray(q), -1, 0)
    seed_psi = np.arctan2(2 * (q1 * q2 + q0 * q3), q0**2 + q1**2 - q2**2 - q3**2)
    seed_theta = np.arcsin(-2 * (q1 * q3 - q0 * q2))
    seed_phi = np.arctan2(2 * (q2 * q3 + q0 * q1), q0**2 - q1**2 - q2**2 + q3**2)
    np.testing.assert_allclose(_wrap(psi2 - seed_psi), 0.0, atol=1e-12)
    np.testing.assert_allclose(theta2, seed_theta, atol=1e-10)
    np.testing.assert_allclose(_wrap(phi2 - seed_phi), 0.0, atol=1e-12)


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_euler321_near_gimbal_lock(sign):
    psi, _, phi = _random_euler(500, seed=11)
    theta = sign * np.deg2rad(90.0 - 1e-6)
    q = Q.quat_from_euler321(psi, theta, phi)
    psi2, theta2, phi2 = Q.euler321_from_quat(q)
    # The attitude is reproduced to round-off; the split of psi/phi is conditioned by 1/cos(theta).
    np.testing.assert_allclose(
        Q.dcm_from_quat(Q.quat_from_euler321(psi2, theta2, phi2)), Q.dcm_from_quat(q), atol=1e-14
    )
    np.testing.assert_allclose(theta2, theta, atol=1e-14)
    np.testing.assert_allclose(_wrap(psi2 - psi), 0.0, atol=1e-7)
    np.testing.assert_allclose(_wrap(phi2 - phi), 0.0, atol=1e-7)
    g = jax.vmap(jax.grad(lambda x: sum(Q.euler321_from_quat(x))))(q)
    assert np.all(np.isfinite(g))


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_euler321_exact_gimbal_lock(sign):
    psi, _, phi = _random_euler(500, seed=12)
    q = Q.quat_from_euler321(psi, sign * np.pi / 2, phi)
    psi2, theta2, phi2 = Q.euler321_from_quat(q)
    assert np.all(phi2 == 0.0)
    np.testing.assert_allclose(theta2, sign * np.pi / 2, atol=1e-15)
    np.testing.assert_allclose(_wrap(psi2 - (psi - sign * phi)), 0.0, atol=1e-14)
    np.testing.assert_allclose(
        Q.dcm_from_quat(Q.quat_from_euler321(psi2, theta2, phi2)), Q.dcm_from_quat(q), atol=1e-15
    )
    g = jax.vmap(jax.grad(lambda x: sum(Q.euler321_from_quat(x))))(q)
    assert np.all(np.isfinite(g))
    # Exactly representable lock: q = [1, 0, 1, 0]/sqrt(2) (theta = +90 deg).
    ql = jnp.array([1.0, 0.0, sign, 0.0]) / np.sqrt(2.0)
    angles = Q.euler321_from_quat(ql)
    np.testing.assert_allclose(angles, [0.0, sign * np.pi / 2, 0.0], atol=1e-15)
    assert np.all(np.isfinite(jax.grad(lambda x: sum(Q.euler321_from_quat(x)))(ql)))


# --- Kinematics ---------------------------------------------------------------------------


def _rk4(f, y0, dt, n):
    def step(y, _):
        k1 = f(y)
        k2 = f(y + 0.5 * dt * k1)
        k3 = f(y + 0.5 * dt * k2)
        k4 = f(y + dt * k3)
        return y + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4), None

    return jax.lax.scan(step, y0, None, length=n)[0]


@pytest.mark.parametrize("gain", [0.0, 1.0])
def test_constant_rate_kinematics_matches_closed_form(gain):
    q0 = jnp.asarray(_random_quats(4, seed=13))
    w_b = jnp.array([[0.3, -0.2, 0.5], [0.0, 0.0, 1.0], [1e-3, 0.0, 0.0], [0.0, 0.0, 0.0]])
    t, n = 10.0, 2000
    q_t = jax.jit(_rk4, static_argnums=(0, 3))(
        lambda q: Q.quat_derivative(q, w_b, gain), q0, t / n, n
    )
    exact = Q.qmul(q0, Q.quat_from_rotation_vector(w_b * t))  # q0 (x) exp(1/2 w t)
    np.testing.assert_allclose(q_t, exact, atol=1e-10)


def test_norm_stabilisation_from_a_perturbed_start():
    q_unit = jnp.asarray(_random_quats(1, seed=14)[0])
    w_b, k, n0 = jnp.array([0.4, 0.1, -0.3]), 1.0, 1.05**2
    f = lambda q: Q.quat_derivative(q, w_b, k)  # noqa: E731
    for t in (1.0, 5.0, 20.0):
        q_t = _rk4(f, 1.05 * q_unit, 1e-3, int(round(t / 1e-3)))
        # |q|^2 follows the logistic law d n / dt = 2 k (1 - n) n; the attitude is untouched.
        n_exact = 1.0 / (1.0 + (1.0 / n0 - 1.0) * np.exp(-2 * k * t))
        np.testing.assert_allclose(jnp.dot(q_t, q_t), n_exact, atol=1e-11)
        exact = Q.qmul(q_unit, Q.quat_from_rotation_vector(w_b * t))
        np.testing.assert_allclose(Q.qnormalize(q_t), exact, atol=1e-11)
    assert abs(float(jnp.linalg.norm(q_t)) - 1.0) < 1e-12
    # Without the term the norm error stays.
    q_free = _rk4(lambda q: Q.quat_derivative(q, w_b, 0.0), 1.05 * q_unit, 1e-3, 5000)
    assert abs(float(jnp.linalg.norm(q_free)) - 1.05) < 1e-10


# --- Rotation vectors and attitude error --------------------------------------------------


def test_axis_angle_round_trip():
    rng = np.random.default_rng(15)
    axis = rng.normal(size=(N, 3))
    angle = rng.uniform(0.0, np.pi * 0.999, N)
    angle[:5] = [0.0, 1e-12, 1e-8, 1e-5, 2e-4]
    q = Q.quat_from_axis_angle(axis, angle)
    rv = axis / np.linalg.norm(axis, axis=-1, keepdims=True) * angle[:, None]
    np.testing.assert_allclose(Q.quat_from_rotation_vector(rv), q, atol=1e-15)
    np.testing.assert_allclose(Q.axis_angle_from_quat(q), rv, atol=1e-14)
    np.testing.assert_allclose(Q.axis_angle_from_quat(-q), rv, atol=1e-14)  # shortest path
    np.testing.assert_allclose(Q.axis_angle_from_quat(3.0 * q), rv, atol=1e-14)  # scale-free
    assert np.all(Q.quat_from_axis_angle(jnp.zeros(3), 1.0) == jnp.array([np.cos(0.5), 0, 0, 0]))


def test_rotation_vector_maps_are_smooth_at_zero():
    jac = jax.jacfwd(Q.axis_angle_from_quat)(jnp.array([1.0, 0, 0, 0]))
    np.testing.assert_allclose(jac[:, 1:], 2.0 * np.eye(3), atol=1e-15)
    np.testing.assert_allclose(jac[:, 0], 0.0, atol=1e-15)
    jac = jax.jacfwd(Q.quat_from_rotation_vector)(jnp.zeros(3))
    np.testing.assert_allclose(jac[1:], 0.5 * np.eye(3), atol=1e-15)
    # The series and the exact branch agree across the switch.
    for a in (1.99e-4, 2.01e-4):
        rv = jnp.array([a, 0.0, 0.0])
        np.testing.assert_allclose(
            Q.quat_from_rotation_vector(rv), [np.cos(a / 2), np.sin(a / 2), 0, 0], atol=1e-17
        )
        np.testing.assert_allclose(
            Q.axis_angle_from_quat(Q.quat_from_rotation_vector(rv)), rv, atol=1e-18, rtol=1e-13
        )


def test_quat_error():
    q_cmd = jnp.asarray(_random_quats(200, seed=16))
    np.testing.assert_allclose(Q.quat_error(q_cmd, q_cmd), 0.0, atol=1e-15)
    np.testing.assert_allclose(Q.quat_error(q_cmd, -q_cmd), 0.0, atol=1e-15)
    delta = np.random.default_rng(17).normal(size=(200, 3)) * 1e-3
    q = Q.qmul(q_cmd, Q.quat_from_rotation_vector(delta))
    err = Q.quat_error(q_cmd, q)
    angle = np.linalg.norm(delta, axis=-1, keepdims=True)
    np.testing.assert_allclose(err, 2 * np.sin(angle / 2) * delta / angle, atol=1e-15)
    np.testing.assert_allclose(err, delta, atol=1e-8)  # O(|delta|^3 / 24)
    np.testing.assert_allclose(Q.quat_error(q_cmd, -q), err, atol=1e-15)
    big = Q.quat_error(
        jnp.array([1.0, 0, 0, 0]), Q.quat_from_axis_angle(jnp.array([0, 0, 1.0]), 3.0)
    )
    np.testing.assert_allclose(big, [0, 0, 2 * np.sin(1.5)], atol=1e-15)


def test_dcm_error_is_quat_error_of_the_matrices():
    q_cmd = jnp.asarray(_random_quats(200, seed=30))
    c_cmd = Q.dcm_from_quat(q_cmd)
    np.testing.assert_allclose(Q.dcm_error(c_cmd, c_cmd), 0.0, atol=1e-15)
    # Small errors (a control law's): the closed form 2 sin(angle / 2) axis, as quat_error.
    delta = np.random.default_rng(31).normal(size=(200, 3)) * 1e-3
    q = Q.qmul(q_cmd, Q.quat_from_rotation_vector(delta))
    err = Q.dcm_error(c_cmd, Q.dcm_from_quat(q))
    angle = np.linalg.norm(delta, axis=-1, keepdims=True)
    np.testing.assert_allclose(err, 2 * np.sin(angle / 2) * delta / angle, atol=1e-15)
    np.testing.assert_allclose(err, Q.quat_error(q_cmd, q), atol=1e-15)
    # Any rotation short of 180 degrees: as quat_error of Shepperd's quaternions.
    q = jnp.asarray(_random_quats(200, seed=32))
    np.testing.assert_allclose(
        Q.dcm_error(c_cmd, Q.dcm_from_quat(q)), Q.quat_error(q_cmd, q), atol=1e-9
    )
    big = Q.dcm_error(
        jnp.eye(3), Q.dcm_from_quat(Q.quat_from_axis_angle(jnp.array([0, 0, 1.0]), 3.0))
    )
    np.testing.assert_allclose(big, [0, 0, 2 * np.sin(1.5)], atol=1e-14)
    # At 180 degrees the axis is undefined: finite, with finite gradients.
    flip = Q.dcm_from_quat(jnp.array([0.0, 1.0, 0.0, 0.0]))
    assert np.all(np.isfinite(Q.dcm_error(jnp.eye(3), flip)))
    grad = jax.grad(lambda c: jnp.sum(Q.dcm_error(jnp.eye(3), c)))(flip)
    assert np.all(np.isfinite(grad))


# --- Vectorisation, transformations, input checks -----------------------------------------


def test_vectorised_over_batch_and_time():
    b, t = 3, 5
    rng = np.random.default_rng(18)
    q = jnp.asarray(_random_quats(b * t, seed=19).reshape(b, t, 4))
    v = jnp.asarray(rng.normal(size=(b, t, 3)))
    assert Q.qmul(q[:, :1], q[:1]).shape == (b, t, 4)  # broadcasting (b,1) with (1,t)
    assert Q.qrotate(q, v[0, 0]).shape == (b, t, 3)
    assert Q.dcm_from_quat(q).shape == (b, t, 3, 3)
    assert Q.quat_from_dcm(Q.dcm_from_quat(q)).shape == (b, t, 4)
    assert all(a.shape == (b, t) for a in Q.euler321_from_quat(q))
    assert Q.quat_from_euler321(jnp.zeros((b, 1)), jnp.zeros(t), 0.0).shape == (b, t, 4)
    assert Q.quat_derivative(q, v).shape == (b, t, 4)
    assert Q.quat_derivative(q, v, jnp.ones(t)).shape == (b, t, 4)
    assert Q.quat_from_axis_angle(v, jnp.ones((b, t))).shape == (b, t, 4)
    assert Q.axis_angle_from_quat(q).shape == (b, t, 3)
    assert Q.quat_error(q[0], q).shape == (b, t, 3)
    np.testing.assert_allclose(jax.vmap(jax.vmap(Q.qrotate))(q, v), Q.qrotate(q, v), atol=0)
    np.testing.assert_allclose(jax.jit(Q.dcm_from_quat)(q), Q.dcm_from_quat(q), atol=0)


def test_gradients_finite_everywhere():
    points = jnp.array(
        [
            [1.0, 0, 0, 0],
            [0, 1.0, 0, 0],
            [0, 0, 0, 1.0],
            [0.5, 0.5, 0.5, 0.5],
            [1.0, 0, 1.0, 0] / np.sqrt(2.0),
        ]
    )

    def everything(q):
        out = [
            Q.qnormalize(q),
            Q.dcm_from_quat(q).ravel(),
            Q.quat_from_dcm(Q.dcm_from_quat(q)),
            Q.axis_angle_from_quat(q),
            Q.quat_error(q, jnp.array([1.0, 0, 0, 0])),
            jnp.stack(Q.euler321_from_quat(q)),
            Q.quat_derivative(q, jnp.ones(3)),
        ]
        return jnp.sum(jnp.concatenate(out) ** 2)

    g = jax.jit(jax.vmap(jax.grad(everything)))(points)
    assert np.all(np.isfinite(g))


def test_bad_shapes_raise_naming_the_argument():
    with pytest.raises(ValueError, match="p must"):
        Q.qmul(jnp.zeros(3), jnp.zeros(4))
    with pytest.raises(ValueError, match="v must"):
        Q.qrotate(jnp.zeros(4), jnp.zeros(4))
    with pytest.raises(ValueError, match="c must"):
        Q.quat_from_dcm(jnp.zeros((3, 4)))
    with pytest.raises(ValueError, match="w_b must"):
        Q.quat_derivative(jnp.zeros(4), jnp.zeros(2))
