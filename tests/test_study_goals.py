"""One config on many goals through the study harness: the goals' jobs, run_all and its executor (issue 17)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import uvservo
from uvservo.math.goals import sample_goals
from uvservo.study import Executor, Job, run_all
from uvservo.study.execute import chunks
from uvservo.study.goals import first_step_points_left, goal_jobs, goal_scenario

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / "examples" / "configs" / "reference_kinematic.toml"
#: a short run: every goal ends within a few steps, whatever its status
SHORT = ["run.max_iterations=6"]


def test_goal_jobs_replace_the_scenario_table_and_keep_the_overrides():
    goals = sample_goals(3, seed=4, pivot="target")
    points = np.array([[0.1, 0.0, 1.0], [-0.1, 0.05, 1.1], [0.0, -0.1, 0.9], [0.05, 0.1, 1.0]])
    jobs = goal_jobs(CONFIG, ["control.gain=0.3", "scenario.pivot=camera"], goals, points_m=points)
    assert [j.tags["index"] for j in jobs] == [0, 1, 2]
    for i, job in enumerate(jobs):
        assert job.config["control"]["gain"] == 0.3
        scenario = job.config["scenario"]
        assert scenario["rotation_deg"] == goals.rotation_deg[i].tolist()
        assert scenario["translation_m"] == goals.translation_m[i].tolist()
        assert scenario["pivot"] == "target"  # the goal's, not the override's
        assert np.array_equal(scenario["points_m"], points)
    plain = goal_jobs(CONFIG, [], goals, pivot=False)[0].config["scenario"]
    assert set(plain) == {"rotation_deg", "translation_m"}
    assert goal_scenario([1, 2, 3], [0, 0, 0.1]) == {"rotation_deg": [1.0, 2.0, 3.0], "translation_m": [0.0, 0.0, 0.1]}


@pytest.mark.parametrize("seed", [0, 7])
def test_a_goal_job_runs_as_the_config_with_that_scenario(seed):
    goals = sample_goals(1, seed=seed)
    (row,) = run_all(goal_jobs(CONFIG, SHORT, goals, records=("points",)))
    config = uvservo.load_config(CONFIG, ["run.progress=false", *SHORT])
    scenario = uvservo.ScenarioConfig(rotation_deg=tuple(goals.rotation_deg[0]), translation_m=tuple(goals.translation_m[0]))
    record = uvservo.Pipeline.from_config(config).run(scenario)
    assert (row.status, row.iterations) == (record.status, record.iterations)
    assert row.final_position_error_m == record.final_position_error_m
    assert np.array_equal(row.arrays["points"], np.asarray(record.points), equal_nan=True)
    assert set(row.arrays) == {"points"}


def test_run_all_gives_the_rows_in_job_order_on_every_executor():
    goals = sample_goals(5, seed=2)
    jobs = goal_jobs(CONFIG, SHORT, goals)
    serial = run_all(jobs)
    parallel = run_all(jobs, Executor(2))
    assert [r["index"] for r in serial] == [r["index"] for r in parallel] == list(range(5))
    def measured(row):
        return {k: v for k, v in row.summary.items() if k not in ("wall_time_s", "mean_step_time_s")}

    assert [measured(r) for r in serial] == [measured(r) for r in parallel]
    assert {r.status for r in serial} and all(r.iterations <= 6 for r in serial)
    assert run_all([]) == []


def test_run_all_keeps_a_job_list_as_jobs():
    job = Job(str(CONFIG), tuple(SHORT), label="F", tags={"k": 1})
    (row,) = run_all([job])
    assert (row.label, row["k"]) == ("F", 1)


@pytest.mark.parametrize("n, size, workers", [(0, 3, 1), (1, 4, 2), (17, 3, 2), (200, 12, 2)])
def test_chunks_keep_every_item_once_in_order(n, size, workers):
    parts = chunks(list(range(n)), size, workers)
    assert [i for c in parts for i in c] == list(range(n))
    assert all(1 <= len(c) <= size for c in parts)


def test_first_step_points_left_is_the_first_step_with_a_missing_point():
    points = np.zeros((5, 4, 2))
    assert first_step_points_left(points) is None
    points[3, 2, 0] = np.nan
    points[4] = np.nan
    assert first_step_points_left(points) == 3
    assert first_step_points_left(np.empty((0, 4, 2))) is None


def test_goal_jobs_keep_the_configs_target_and_mount():
    config = Path(__file__).resolve().parents[1] / "examples" / "configs" / "eye_to_hand.toml"
    goals = sample_goals(3, seed=0)
    jobs = goal_jobs(config, ["scenario.hand_offset_m=0.12"], goals)
    for i, job in enumerate(jobs):
        scenario = job.config["scenario"]
        assert scenario["mount"] == "eye-to-hand" and scenario["target"] == "tag-box"
        assert scenario["hand_offset_m"] == 0.12 and scenario["target_turn_deg"] == [45, 35, 0]
        assert scenario["rotation_deg"] == [float(v) for v in goals.rotation_deg[i]]
