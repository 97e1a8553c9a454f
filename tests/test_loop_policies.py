"""The loop's small parts, each alone: the exploration policy, the goal-Jacobian blend, the ending, the status line."""

from __future__ import annotations

import io

import numpy as np
import pytest

from uvservo import RunConfig
from uvservo.servo import (
    Ending,
    ExplorationPolicy,
    GoalJacobianBlend,
    MeanPoseEnding,
    NeverExplore,
    Progress,
    ending_for,
    exploration_policy,
    goal_jacobian_blend,
)
from uvservo.servo.noise import Settings
from uvservo.servo.triggers import DECLINE, EXPLORE


class Asking:
    """An estimator stand-in that asks for exploration at the given steps and counts the questions."""

    def __init__(self, at=()):
        self.at, self.asked = set(at), []

    def needs_exploration(self, q):
        self.asked.append(int(q[0]))
        return int(q[0]) in self.at


def _decide(policy, errors, estimator, episodes=lambda k: 0):
    return [policy.decide(k, e, estimator, np.array([k]), episodes(k)) for k, e in enumerate(errors)]


def test_the_estimator_decides_alone_by_default():
    est = Asking(at=[0, 3])
    policy = ExplorationPolicy()
    assert _decide(policy, [5.0, 4.0, 3.0, 2.0, 1.0], est) == [EXPLORE, None, None, EXPLORE, None]
    assert est.asked == [0, 1, 2, 3, 4]


def test_error_growth_explores_without_asking_the_estimator():
    est = Asking()
    policy = ExplorationPolicy(on_error_growth=True)
    assert _decide(policy, [5.0, 4.0, 4.5, 4.0, 4.2], est) == [None, None, EXPLORE, None, EXPLORE]
    assert est.asked == [0, 1, 3]  # not asked where the error grew


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_a_stall_explores_every_stall_steps_until_the_error_falls_five_percent(seed):
    rng = np.random.default_rng(seed)
    stall = int(rng.integers(2, 6))
    # a first fall, then an error that never gets 5 % below its best
    errors = [10.0, 5.0] + list(5.0 * (1 - 0.04 * rng.random(3 * stall)))
    decisions = _decide(ExplorationPolicy(stall_steps=stall), errors, Asking())
    explored = [k for k, d in enumerate(decisions) if d == EXPLORE]
    assert explored == [1 + stall * i for i in range(1, 4)]


def test_past_the_cap_requests_are_declined():
    est = Asking(at=range(10))
    policy = ExplorationPolicy(max_explorations=2)
    runs = []

    def episodes(k):
        return len(runs)

    out = []
    for k in range(4):
        d = policy.decide(k, 1.0, est, np.array([k]), episodes(k))
        if d == EXPLORE:
            runs.append(k)
        out.append(d)
    assert out == [EXPLORE, EXPLORE, DECLINE, DECLINE]


def test_the_policy_follows_the_run_settings_and_never_explores_for_an_analytic_estimator():
    run = RunConfig(explore_on_error_growth=True, explore_on_stall_steps=7, max_explorations=3)
    policy = exploration_policy(run)
    assert (policy.on_error_growth, policy.stall_steps, policy.max_explorations) == (True, 7, 3)
    never = exploration_policy(run, analytic=True)
    assert isinstance(never, NeverExplore)
    est = Asking(at=range(5))
    assert _decide(never, [1.0, 2.0, 3.0], est) == [None, None, None] and est.asked == []


def test_reset_forgets_the_previous_run():
    policy = ExplorationPolicy(on_error_growth=True)
    _decide(policy, [1.0, 2.0], Asking())
    policy.reset()
    assert policy.decide(1, 1.5, Asking(), np.array([1]), 0) is None  # 1.5 is not growth over a fresh start


# ---------------------------------------------------------------- the blend


@pytest.mark.parametrize("seed", [0, 3])
def test_the_blend_goes_linearly_from_the_estimate_to_j_desired(seed):
    rng = np.random.default_rng(seed)
    J, J_d = rng.normal(size=(12, 6)), rng.normal(size=(12, 6))
    blend = GoalJacobianBlend(within_px=10.0)
    np.testing.assert_array_equal(blend(J, J_d, 12.0, 1.0), J)  # farther than within_px
    np.testing.assert_array_equal(blend(J, J_d, 10.0, 1.0), J)
    np.testing.assert_array_equal(blend(J, J_d, 1.0, 1.0), J_d)  # at the tolerance: J_desired alone
    np.testing.assert_array_equal(blend(J, J_d, 0.5, 1.0), J_d)
    e = float(rng.uniform(1.0, 10.0))
    w = (10.0 - e) / 9.0
    assert blend.weight(e, 1.0) == pytest.approx(w)
    np.testing.assert_allclose(blend(J, J_d, e, 1.0), w * J_d + (1 - w) * J, rtol=1e-14)
    assert blend.weight(20.0, 1.0) == 0.0 and blend.weight(0.0, 1.0) == 1.0


def test_the_blend_runs_only_with_frame_noise_and_a_learning_estimator():
    run = RunConfig()
    assert goal_jacobian_blend(run, 0.0) is None  # no noise between frames
    assert goal_jacobian_blend(run, 0.5, analytic=True) is None
    assert goal_jacobian_blend(RunConfig(goal_jacobian_px=None), 0.5) is None
    assert goal_jacobian_blend(run, 0.5).within_px == run.goal_jacobian_px


# ---------------------------------------------------------------- the ending


def _settings(settle_steps: int, frame_noise_px: float) -> Settings:
    return Settings.resolve(RunConfig(settle_steps=settle_steps), frame_noise_px, 6, frame_noise_px)


def test_with_frame_noise_a_converged_run_ends_at_the_mean_of_the_averaged_poses():
    ending = ending_for(_settings(3, 0.5))
    assert isinstance(ending, MeanPoseEnding) and ending.steps == 3
    rng = np.random.default_rng(5)
    poses = rng.normal(size=(5, 6))
    for q in poses:
        ending.observe(q)
    qdot, (status, reason) = ending.final_command(("converged", "image error 0.4 px"), poses[-1], 0.5)
    np.testing.assert_allclose(poses[-1] + 0.5 * qdot, poses[-3:].mean(axis=0), rtol=1e-12)
    assert status == "converged" and reason == "image error 0.4 px; ended at the mean of their 3 poses"
    assert ending.final_command(("max_iterations", "not converged"), poses[-1], 0.5) is None


@pytest.mark.parametrize("settle, noise", [(3, 0.0), (1, 0.5)])
def test_otherwise_a_run_ends_where_it_stands(settle, noise):
    ending = ending_for(_settings(settle, noise))
    assert type(ending) is Ending
    ending.observe(np.zeros(6))
    assert ending.final_command(("converged", "ok"), np.zeros(6), 1.0) is None


# ---------------------------------------------------------------- the status line


def test_the_status_line_names_the_image_error_it_shows():
    stream = io.StringIO()
    Progress(100, stream, views=10).show(3, 0.5, 0.298)
    assert "image error (mean of 10 views) 2.980e-01 px" in stream.getvalue()
    stream = io.StringIO()
    Progress(100, stream).show(3, 0.5, 0.298)
    assert "image error 2.980e-01 px" in stream.getvalue()
