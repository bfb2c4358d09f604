"""lfd.manifolds: conventions (the book's Implementation notes) and the Riemannian maps,
property-based."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from scipy.spatial.transform import Rotation

from lfd.manifolds import (
    R3S3,
    Euclidean,
    Product,
    Sphere3,
    check_unit_quaternion,
    matrix_to_quat,
    min_jerk,
    pose_inv,
    pose_mul,
    quat_conj,
    quat_exp,
    quat_from_xyzw,
    quat_log,
    quat_mul,
    quat_right_matrix,
    quat_to_matrix,
    quat_to_xyzw,
    rotvec_to_matrix,
    slerp,
    tangent_diagonal,
    yaw_of,
)

S3 = Sphere3()
SETTINGS = settings(max_examples=60, deadline=None)

finite = st.floats(-1.0, 1.0, allow_nan=False, allow_infinity=False)
vec3 = arrays(np.float64, 3, elements=finite)
vec4 = arrays(np.float64, 4, elements=finite).filter(lambda q: np.linalg.norm(q) > 1e-3)


def unit(q):
    return q / np.linalg.norm(q)


quats = vec4.map(unit)


@st.composite
def rotvecs(draw, max_angle=np.pi - 1e-3):
    """Rotation vectors with angle in [0, max_angle]."""
    axis = draw(vec3.filter(lambda v: np.linalg.norm(v) > 1e-3))
    angle = draw(st.floats(0.0, max_angle))
    return unit(axis) * angle


poses = st.tuples(vec3, quats).map(lambda pq: np.concatenate([pq[0], pq[1]]))


# --- quaternion conventions ----------------------------------------------------------------
@SETTINGS
@given(quats)
def test_xyzw_round_trip_and_agrees_with_scipy(q):
    np.testing.assert_allclose(quat_from_xyzw(quat_to_xyzw(q)), q)
    np.testing.assert_allclose(quat_to_xyzw(q), [q[1], q[2], q[3], q[0]])
    R_scipy = Rotation.from_quat(quat_to_xyzw(q)).as_matrix()  # scipy: (x, y, z, w)
    np.testing.assert_allclose(quat_to_matrix(q), R_scipy, atol=1e-12)


@SETTINGS
@given(quats, quats, vec3)
def test_quat_mul_composes_rotations(q1, q2, v):
    R = quat_to_matrix(quat_mul(q1, q2))
    np.testing.assert_allclose(R @ v, quat_to_matrix(q1) @ (quat_to_matrix(q2) @ v), atol=1e-12)


@SETTINGS
@given(quats)
def test_matrix_quat_round_trip(q):
    q2 = matrix_to_quat(quat_to_matrix(q))
    assert q2[0] >= 0
    assert min(np.abs(q2 - q).max(), np.abs(q2 + q).max()) < 1e-9


@SETTINGS
@given(vec3.filter(lambda v: np.linalg.norm(v) > 1e-3))
def test_matrix_quat_round_trip_at_180_degrees(axis):
    q = np.concatenate([[0.0], unit(axis)])  # w = 0: a half turn
    R = quat_to_matrix(q)
    q2 = matrix_to_quat(R)
    np.testing.assert_allclose(quat_to_matrix(q2), R, atol=1e-12)
    assert min(np.abs(q2 - q).max(), np.abs(q2 + q).max()) < 1e-9


def test_matrix_to_quat_is_batched():
    rng = np.random.default_rng(0)
    q = np.array([unit(v) for v in rng.normal(size=(2, 3, 4)).reshape(-1, 4)]).reshape(2, 3, 4)
    R = quat_to_matrix(q)
    assert R.shape == (2, 3, 3, 3)
    np.testing.assert_allclose(quat_to_matrix(matrix_to_quat(R)), R, atol=1e-12)


@SETTINGS
@given(rotvecs())
def test_quat_exp_log_inverse(w):
    np.testing.assert_allclose(quat_log(quat_exp(w)), w, atol=1e-9)
    np.testing.assert_allclose(rotvec_to_matrix(w), Rotation.from_rotvec(w).as_matrix(), atol=1e-12)


def test_quat_log_at_half_turn_is_pi_without_warnings():
    # regression: 2 / w was evaluated (and warned: divide by zero) at w = 0
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        w = quat_log(np.array([[0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 0.6, 0.8]]))
    np.testing.assert_allclose(np.linalg.norm(w, axis=1), np.pi)


def test_quat_log_small_angles_are_exact():
    for angle in [0.0, 1e-12, 1e-7, 1e-5]:
        w = np.array([angle, 0.0, 0.0])
        np.testing.assert_allclose(quat_log(quat_exp(w)), w, atol=1e-18, rtol=1e-12)


# --- S^3 and R^3 x S^3 ---------------------------------------------------------------------
@SETTINGS
@given(quats, rotvecs())
def test_s3_exp_log_inverse_within_injectivity_radius(x, v):
    np.testing.assert_allclose(S3.log(x, S3.exp(x, v)), v, atol=1e-9)


@SETTINGS
@given(quats, quats)
def test_s3_log_identifies_q_and_minus_q(x, y):
    assume(abs(x @ y) > 1e-6)  # at exactly a half turn both +-pi axis are shortest
    v = S3.log(x, y)
    np.testing.assert_allclose(S3.log(x, -y), v, atol=1e-12)
    np.testing.assert_allclose(S3.log(-x, y), v, atol=1e-12)
    assert np.linalg.norm(v) <= np.pi + 1e-12
    y2 = S3.exp(x, v)  # the same rotation as y
    assert min(np.abs(y2 - y).max(), np.abs(y2 + y).max()) < 1e-9


@SETTINGS
@given(quats, rotvecs(np.pi - 0.05), vec3, vec3)
def test_s3_transport_is_an_isometry_and_maps_log_to_minus_log(x, u, a, b):
    y = S3.exp(x, u)
    Ta, Tb = S3.transport(x, y, a), S3.transport(x, y, b)
    np.testing.assert_allclose(Ta @ Tb, a @ b, atol=1e-12)
    np.testing.assert_allclose(S3.transport(x, y, S3.log(x, y)), -S3.log(y, x), atol=1e-9)
    G = S3.transport_matrix(x, y)
    np.testing.assert_allclose(G @ a, Ta, atol=1e-12)
    np.testing.assert_allclose(G.T @ G, np.eye(3), atol=1e-12)


@SETTINGS
@given(quats, rotvecs(np.pi - 0.05), vec3)
def test_s3_transport_equals_the_embedded_great_circle_transport(x, u, v):
    """Parallel transport on the unit sphere in R^4, with world rotation vectors as tangents."""
    y = S3.exp(x, u)
    dx = 0.5 * quat_mul(np.concatenate([[0.0], v]), x)  # tangent vector of R^4 at x
    theta = np.arccos(np.clip(x @ y, -1.0, 1.0))
    if theta < 1e-9:
        expected = v
    else:
        e = unit(y - np.cos(theta) * x)
        dy = dx + (e @ dx) * ((np.cos(theta) - 1.0) * e - np.sin(theta) * x)
        expected = 2.0 * quat_mul(dy, quat_conj(y))[1:]
    np.testing.assert_allclose(S3.transport(x, y, v), expected, atol=1e-9)


@SETTINGS
@given(poses, vec3, rotvecs())
def test_r3s3_exp_log_inverse(x, dp, w):
    v = np.concatenate([dp, w])
    np.testing.assert_allclose(R3S3.log(x, R3S3.exp(x, v)), v, atol=1e-9)
    assert R3S3.dim == 7 and R3S3.tdim == 6


@SETTINGS
@given(poses, poses, arrays(np.float64, 6, elements=finite))
def test_r3s3_transport_matrix_is_orthogonal(x, y, a):
    G = R3S3.transport_matrix(x, y)
    np.testing.assert_allclose(G.T @ G, np.eye(6), atol=1e-12)
    np.testing.assert_allclose(G @ a, R3S3.transport(x, y, a), atol=1e-12)
    np.testing.assert_allclose(G[:3, :3], np.eye(3))


@SETTINGS
@given(poses, poses, poses)
def test_frames_are_isometries_and_log_is_equivariant(frame_pose, x, y):
    """Log_{A x + b}(A y + b) = blkdiag(R, R) Log_x(y): what makes TP-GMMs work on poses."""
    b, A = R3S3.frame_from_pose(frame_pose)
    xw, yw = R3S3.to_world(b, A, x), R3S3.to_world(b, A, y)
    np.testing.assert_allclose(R3S3.to_local(b, A, xw)[:3], x[:3], atol=1e-12)
    q_back = R3S3.to_local(b, A, xw)[3:]
    assert min(np.abs(q_back - x[3:]).max(), np.abs(q_back + x[3:]).max()) < 1e-9
    M = R3S3.frame_tangent(A)
    lhs, rhs = R3S3.log(xw, yw), M @ R3S3.log(x, y)
    if np.linalg.norm(R3S3.log(x, y)[3:]) < np.pi - 1e-6:  # away from the cut locus
        np.testing.assert_allclose(lhs, rhs, atol=1e-8)


def test_euclidean_frames_batched_any_leading_shape():
    # regression: to_local transposed the whole array, wrong beyond 2-D
    E = Euclidean(2)
    A, b = np.array([[2.0, 1.0], [0.0, 1.0]]), np.array([1.0, 2.0])
    rng = np.random.default_rng(0)
    for shape in [(2,), (5, 2), (3, 5, 2)]:
        x = rng.normal(size=shape)
        y = E.to_local(b, A, x)
        assert y.shape == shape
        np.testing.assert_allclose(E.to_world(b, A, y), x)
        np.testing.assert_allclose(y, np.linalg.solve(A, (x - b).reshape(-1, 2).T).T.reshape(shape))


def test_products_split_and_join():
    m = Product([Euclidean(2), Sphere3(), Euclidean(1)])
    assert m.dim == 7 and m.tdim == 6 and m.name == "R^2 x S^3 x R^1"
    rng = np.random.default_rng(1)
    x = np.concatenate([rng.normal(size=2), unit(rng.normal(size=4)), rng.normal(size=1)])
    v = rng.normal(size=6) * 0.3
    np.testing.assert_allclose(m.log(x, m.exp(x, v)), v, atol=1e-12)
    assert R3S3 == Product([Euclidean(3), Sphere3()]) and R3S3 != Euclidean(7)


# --- checks --------------------------------------------------------------------------------
def test_checks_name_the_problem():
    with pytest.raises(ValueError, match=r"not a unit quaternion at index \(1,\)"):
        check_unit_quaternion(np.array([[1.0, 0, 0, 0], [1.0, 1.0, 0, 0]]))
    with pytest.raises(ValueError, match="non-finite"):
        check_unit_quaternion(np.array([np.nan, 0, 0, 0]))
    with pytest.raises(ValueError, match="shape"):
        check_unit_quaternion(np.ones(3))
    with pytest.raises(ValueError, match=r"orientation part.*index \(0,\)"):
        R3S3.check(np.array([[0.0, 0, 0, 2.0, 0, 0, 0]]), "demo")
    with pytest.raises(ValueError, match=r"NaN.*\(0,\)"):
        R3S3.check(np.array([[np.nan, 0, 0, 1.0, 0, 0, 0]]), "demo")
    with pytest.raises(ValueError, match=r"shape \(\.\.\., 7\)"):
        R3S3.check(np.zeros((3, 6)), "demo")
    with pytest.raises(ValueError, match=">= 1"):
        Euclidean(0)


# ---------------------------------------------------------------------------------------------
# Shared helpers: right-multiplication matrix, slerp, minimum jerk, poses, diagonal gains
# ---------------------------------------------------------------------------------------------
@SETTINGS
@given(quats, quats)
def test_quat_right_matrix_is_right_multiplication(a, q):
    np.testing.assert_allclose(quat_right_matrix(q) @ a, quat_mul(a, q), atol=1e-15)
    batch = np.stack([q, quat_conj(q)])
    assert quat_right_matrix(batch).shape == (2, 4, 4)
    np.testing.assert_array_equal(quat_right_matrix(batch)[1], quat_right_matrix(quat_conj(q)))


@SETTINGS
@given(quats, rotvecs(np.pi - 0.05), st.floats(0.0, 1.0))
def test_slerp_follows_the_geodesic(q0, w, a):
    q1 = quat_mul(quat_exp(w), q0)
    np.testing.assert_allclose(slerp(q0, q1, 0.0), q0, atol=1e-12)
    assert abs(abs(slerp(q0, q1, 1.0) @ q1) - 1.0) < 1e-12  # q1 up to sign
    # the rotation from q0 is a times the whole one (closed form of the geodesic)
    np.testing.assert_allclose(quat_log(quat_mul(slerp(q0, q1, a), quat_conj(q0))), a * w,
                               atol=1e-9)
    rows = slerp(np.stack([q0, q0]), np.stack([q1, q1]), np.array([0.0, a]))
    np.testing.assert_array_equal(rows[1], slerp(q0, q1, a))


def test_min_jerk_closed_form_and_derivatives():
    s = np.linspace(-0.2, 1.2, 141)
    m, dm, ddm = min_jerk(s, 2)
    u = np.clip(s, 0.0, 1.0)
    np.testing.assert_allclose(m, u**3 * (10 - 15 * u + 6 * u**2), atol=1e-14)
    assert m[0] == 0.0 and m[-1] == 1.0 and dm[0] == dm[-1] == 0.0 and ddm[0] == ddm[-1] == 0.0
    inner = (s > 0.01) & (s < 0.99)
    h = 1e-6
    fd = (min_jerk(s + h) - min_jerk(s - h)) / (2 * h)
    np.testing.assert_allclose(dm[inner], fd[inner], atol=1e-7)
    fd2 = (min_jerk(s + h, 1)[1] - min_jerk(s - h, 1)[1]) / (2 * h)
    np.testing.assert_allclose(ddm[inner], fd2[inner], atol=1e-6)
    # a scalar gives floats, evaluated as Python does it, and agrees with the array path
    for x in (0.0, 0.3, 0.5, 1.0, 1.7):
        ms, dms = min_jerk(x, 1)
        assert type(ms) is float and type(dms) is float
        assert ms == pytest.approx(float(min_jerk(np.array([x]))[0]), abs=1e-15)
    assert min_jerk(0.25) == 10 * 0.25**3 - 15 * 0.25**4 + 6 * 0.25**5
    with pytest.raises(ValueError, match="derivatives"):
        min_jerk(0.5, 3)


@SETTINGS
@given(poses, poses)
def test_pose_inv_undoes_pose_mul(a, b):
    np.testing.assert_allclose(pose_mul(pose_inv(a), pose_mul(a, b)), b, atol=1e-12)
    ident = pose_mul(a, pose_inv(a))
    np.testing.assert_allclose(ident[:3], 0.0, atol=1e-12)
    assert abs(abs(ident[3]) - 1.0) < 1e-12


@SETTINGS
@given(st.floats(-np.pi + 1e-6, np.pi - 1e-6))
def test_yaw_of_a_rotation_about_z(yaw):
    q = np.array([np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)])
    assert yaw_of(q) == pytest.approx(yaw, abs=1e-12)


def test_tangent_diagonal():
    np.testing.assert_array_equal(tangent_diagonal(400, 40), [400, 400, 400, 40, 40, 40])
    d = tangent_diagonal([1, 2, 3], 4.5)
    assert d.dtype == float and d.flags.writeable
    np.testing.assert_array_equal(d, [1, 2, 3, 4.5, 4.5, 4.5])
    with pytest.raises(ValueError):
        tangent_diagonal([1, 2], 3)


def test_xyzw_reorder_refuses_other_shapes():
    with pytest.raises(ValueError, match=r"\(\.\.\., 4\)"):
        quat_from_xyzw([1.0, 0.0, 0.0])
    with pytest.raises(ValueError, match=r"\(\.\.\., 4\)"):
        quat_to_xyzw(np.zeros((2, 3)))


# the compiled single-pose Exp / Log of the executor's 1 kHz loop (lfd._qkernels) against the
# numpy maps they replace there: the same operations in the same order, so the same bits,
# across the series branches (|v_rot| < 1e-4 for Exp, |v| < 1e-6 for Log) and both signs of q
@SETTINGS
@given(poses, vec3, rotvecs(), st.floats(-14.0, 0.0), st.booleans())
def test_compiled_single_pose_exp_log_are_r3s3s_bits(x, dp, w, log_scale, flip):
    from lfd._qkernels import exp_pose, log_pose

    v = np.concatenate([dp, w * 10.0 ** log_scale])
    y = exp_pose(x, v, np.empty(7))
    np.testing.assert_array_equal(y, R3S3.exp(x, v))
    y[3:] /= np.linalg.norm(y[3:])
    if flip:
        y[3:] *= -1.0
    np.testing.assert_array_equal(log_pose(x, y, np.empty(6)), R3S3.log(x, y))
    out = np.empty(7)
    assert exp_pose(x, v, out) is out  # written in place (the executor's anchor pose)
