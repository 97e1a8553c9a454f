"""The fixed projective frame: ground truth from known cameras, including the degenerate ends."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from uvservo.errors import DegenerateGeometryError
from uvservo.geometry import projective_frame, trifocal_raw
from uvservo.geometry.synthetic import PAPER_K as K
from uvservo.geometry.synthetic import pose_views, poses_about
from uvservo.math.projection import camera_matrix
from uvservo.math.transforms import euler_xyz_deg, make_transform


def _pose(rot, trans):
    return make_transform(euler_xyz_deg(rot), trans)


def _unit(T):
    T = T.reshape(-1)
    return T / np.linalg.norm(T)


def _frame(T_d, rng):
    aux = pose_views(poses_about(T_d, 4, rng))
    return projective_frame(*pose_views([np.eye(4), T_d]), aux)


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 2**32 - 1))
def test_resected_tensor_is_the_true_tensor_with_one_sign(seed):
    rng = np.random.default_rng(seed)
    T_d = _pose(rng.uniform(-40, 40, 3) * [0.3, 0.3, 4], rng.uniform(-0.1, 0.1, 3) + [0, 0, 0.2])
    frame = _frame(T_d, rng)
    P_i, P_d = camera_matrix(K, np.eye(4)), camera_matrix(K, T_d)
    signs = []
    # the path includes both degenerate ends of the six-point solver: c = i and c = d
    for t in (0.0, 0.3, 0.7, 1.0):
        T_c = _pose(t * np.array([0, 0, 1.0]), t * T_d[:3, 3])
        T_c[:3, :3] = T_d[:3, :3] if t == 1.0 else T_c[:3, :3]
        P_c = frame.camera(pose_views([T_c])[0])
        est = _unit(trifocal_raw(frame.initial, P_c, frame.desired))
        true = _unit(trifocal_raw(P_i, camera_matrix(K, T_c), P_d))
        signs.append(np.sign(est @ true))
        assert min(np.abs(est - true).max(), np.abs(est + true).max()) < 1e-7
    # cheirality fixes the sign: the same along the whole path
    assert len(set(signs)) == 1


def test_noise_is_averaged_over_the_teaching_views():
    rng = np.random.default_rng(1)
    T_d = _pose([0, 0, 80], [0.02, 0, 0.25])
    aux_poses = poses_about(T_d, 6, rng, translation_m=0.03)
    x_i, x_d, *aux = pose_views([np.eye(4), T_d, *aux_poses], noise_px=0.5, rng=rng)
    frame = projective_frame(x_i, x_d, aux)
    # the refined frame reprojects within the noise
    assert 0.1 < frame.rms_px < 0.6


def test_bad_teaching_views_are_named():
    T_d = _pose([0, 0, 30], [0, 0, 0])  # a pure rotation: the centres coincide
    x_i, x_d, x_a = pose_views([np.eye(4), T_d, _pose([1, 0, 30], [0.02, 0, 0])])
    with pytest.raises(DegenerateGeometryError, match="pure rotation"):
        projective_frame(x_i, x_d, [x_a])
    T_d = _pose([0, 0, 30], [0.05, 0, 0.1])
    (x_d,) = pose_views([T_d])
    with pytest.raises(DegenerateGeometryError, match="needs a third view"):
        projective_frame(x_i, x_d, [])
    with pytest.raises(DegenerateGeometryError, match="at least 6"):
        projective_frame(x_i[:5], x_d[:5], [x_d[:5]])
    with pytest.raises(DegenerateGeometryError, match="NaN|finite"):
        projective_frame(np.full_like(x_i, np.nan), x_d, [x_d])
