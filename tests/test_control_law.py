"""The proportional law (eq. 4-5) and its math."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import uvservo
from uvservo.errors import ConfigError, JointLimitError, SingularJacobianError
from uvservo.math.control import adaptive_gain, clamp_joint_limits, respect_joint_limits, saturate

rng = np.random.default_rng(0)
J = rng.normal(size=(12, 6))
J_d = rng.normal(size=(12, 6))
s = rng.normal(size=12)
s_d = rng.normal(size=12)


def law(**params):
    return uvservo.make("control_laws", "proportional", **params)


def test_eq_4_5_beta_blend():
    qdot = law(gain=0.3, beta=0.25, max_joint_speed_rad_s=1e9).velocity(s, s_d, J, J_d)
    expected = -0.3 * np.linalg.pinv(0.25 * J_d + 0.75 * J) @ (s - s_d)
    assert np.allclose(qdot, expected, atol=1e-12)


@pytest.mark.parametrize("beta, uses", [(0.0, "current"), (1.0, "desired")])
def test_beta_extremes(beta, uses):
    qdot = law(beta=beta, max_joint_speed_rad_s=1e9).velocity(s, s_d, J, J_d)
    M = J if uses == "current" else J_d
    assert np.allclose(qdot, -0.2 * np.linalg.pinv(M) @ (s - s_d), atol=1e-12)


def test_damped_pseudo_inverse():
    lam = 0.5
    qdot = law(beta=0.0, pseudo_inverse="damped", damping=lam, max_joint_speed_rad_s=1e9).velocity(s, s_d, J, None)
    expected = -0.2 * np.linalg.solve(J.T @ J + lam**2 * np.eye(6), J.T @ (s - s_d))
    assert np.allclose(qdot, expected, atol=1e-12)
    with pytest.raises(ConfigError, match="damping > 0"):
        law(pseudo_inverse="damped")


def test_adaptive_gain_is_vispss():
    l0, linf, slope = 4.0, 0.4, 30.0
    for x in (0.0, 0.01, 0.1, 1.0, 10.0):
        assert adaptive_gain(x, l0, linf, slope) == pytest.approx((l0 - linf) * np.exp(-slope * x / (l0 - linf)) + linf)
    assert adaptive_gain(0.0, l0, linf, slope) == pytest.approx(l0)
    assert adaptive_gain(1e6, l0, linf, slope) == pytest.approx(linf)


@settings(max_examples=50, deadline=None)
@given(st.lists(st.floats(-10, 10), min_size=6, max_size=6), st.floats(0.01, 5))
def test_saturation_keeps_direction(values, vmax):
    qdot = np.array(values)
    out = saturate(qdot, vmax)
    assert np.max(np.abs(out)) <= vmax + 1e-12
    if np.linalg.norm(qdot) > 0:
        assert np.allclose(np.cross(out[:3], qdot[:3]), 0, atol=1e-9)
        assert np.dot(out, qdot) >= 0


def test_singular_jacobian_raises():
    Js = J.copy()
    Js[:, 5] = Js[:, 4]
    with pytest.raises(SingularJacobianError, match="singular"):
        law(beta=0.0).velocity(s, s_d, Js, None)
    with pytest.raises(SingularJacobianError, match="non-finite"):
        law(beta=0.0).velocity(s, s_d, np.full_like(J, np.nan), None)
    with pytest.raises(SingularJacobianError, match="needs J_desired"):
        law(beta=0.5).velocity(s, s_d, J, None)


def test_joint_limits_scale_the_step_and_stop_at_the_margin():
    limits = np.array([[-1.0, 1.0]] * 6)
    q = np.zeros(6)
    q[0] = 0.9
    qdot = np.array([1.0, 0.5, 0, 0, 0, 0])
    out = respect_joint_limits(q, qdot, limits, 1.0, 0.02)
    assert q[0] + out[0] == pytest.approx(0.98)
    assert out[1] / out[0] == pytest.approx(0.5)  # direction kept
    q[0] = 0.98
    with pytest.raises(JointLimitError, match="joint 1 .* upper limit"):
        respect_joint_limits(q, qdot, limits, 1.0, 0.02)
    # moving away from the limit is fine
    assert np.allclose(respect_joint_limits(q, -qdot, limits, 1.0, 0.02), -qdot)


def test_constrain_can_be_disabled():
    limits = np.array([[-1.0, 1.0]] * 6)
    q = np.full(6, 0.998)
    qdot = np.ones(6)
    assert np.array_equal(law(joint_limit_margin_rad=None).constrain(q, qdot, limits, 1.0), qdot)
    with pytest.raises(JointLimitError):
        law().constrain(q, qdot, limits, 1.0)


def test_clamping_holds_the_joint_at_its_margin_and_the_others_carry_the_motion():
    limits = np.array([[-1.0, 1.0]] * 6)
    rng = np.random.default_rng(3)
    J = rng.normal(size=(12, 6))
    q = np.zeros(6)
    q[0] = 0.97
    qdot = rng.normal(scale=0.05, size=6)
    qdot[0] = 0.1  # would cross the 0.98 margin
    out = clamp_joint_limits(q, qdot, limits, 1.0, 0.02, J)
    assert q[0] + out[0] == pytest.approx(0.98)
    # the feature change is the commanded one: 12 features, 5 free joints cannot do it exactly, but the best
    residual, unconstrained = J @ out - J @ qdot, J @ qdot
    best = np.linalg.lstsq(J[:, 1:], unconstrained - J[:, 0] * out[0], rcond=None)[0]
    np.testing.assert_allclose(out[1:], best, atol=1e-10)
    assert np.linalg.norm(residual) < np.linalg.norm(unconstrained)
    # within the limits nothing changes
    assert np.array_equal(clamp_joint_limits(np.zeros(6), qdot, limits, 1.0, 0.02, J), qdot)


def test_clamping_stops_when_the_limit_blocks_the_way():
    limits = np.array([[-1.0, 1.0]] * 2)
    J = np.eye(2)  # each joint drives its own feature: the other joint cannot make up for the held one
    with pytest.raises(JointLimitError, match=r"joint 1 .* upper limit.* 0\.0 % of the commanded progress"):
        clamp_joint_limits(np.array([0.98, 0.0]), np.array([1.0, 0.0]), limits, 1.0, 0.02, J)


def test_the_law_clamps_by_default_and_scales_on_request():
    limits = np.array([[-1.0, 1.0]] * 6)
    rng = np.random.default_rng(4)
    J = rng.normal(size=(12, 6))
    s, s_d = J @ rng.normal(scale=0.05, size=6), np.zeros(12)
    for mode in ("clamp", "scale"):
        c = law(joint_limit_mode=mode, beta=0.0, gain=1.0, max_joint_speed_rad_s=10.0, joint_limit_margin_rad=0.02)
        qdot = c.velocity(s, s_d, J, None)
        j = int(np.argmax(np.abs(qdot)))
        q = np.zeros(6)
        q[j] = np.sign(qdot[j]) * (0.98 - 0.5 * abs(qdot[j]))  # half its step from the margin
        out = c.constrain(q, qdot, limits, 1.0)
        assert q[j] + out[j] == pytest.approx(np.sign(qdot[j]) * 0.98)
        ratios = np.delete(out / qdot, j)
        if mode == "clamp":
            assert np.ptp(ratios) > 1e-3  # the others re-solved, not one scale
        else:
            np.testing.assert_allclose(ratios, 0.5)  # one scale for all
