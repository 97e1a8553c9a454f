"""The config models: ``[scenario]``, ``[run]``, the component tables and the whole pipeline file.

The rules every model here follows are those of
:class:`uvservo.component.ComponentConfig` (see :mod:`uvservo.config`).
"""

from __future__ import annotations

from typing import Annotated, Any, Literal

import numpy as np
from pydantic import AfterValidator, BaseModel, ConfigDict, Field, create_model, field_validator, model_validator

from uvservo.component import MODEL_CONFIG, ComponentConfig, check_value
from uvservo.kinds import KINDS

__all__ = [
    "ScenarioConfig",
    "RunConfig",
    "ComponentSpec",
    "PipelineConfig",
    "HealthConfig",
    "DT_S_RANGE",
    "JOINT_STEP_RAD_RANGE",
    "MAX_ITERATIONS",
]


#: bounds of ``run.dt_s``, seconds: a period of 1 us to an hour
DT_S_RANGE = (1e-6, 3600.0)
#: bounds of the joint displacements the loop makes on its own (exploration, dithering, teaching baseline), rad
JOINT_STEP_RAD_RANGE = (1e-9, 1.0)
#: the most steps a run may take
MAX_ITERATIONS = 100_000_000


class _Model(BaseModel):
    """A model under the rules of every config: frozen, unknown keys forbidden, finite numbers, strict booleans."""

    model_config = MODEL_CONFIG

    _check_value = field_validator("*", mode="before")(classmethod(check_value))


def _count_set_by_noise(description: str) -> Any:
    """A count >= 1 whose default (None) the image noise measured at teaching decides."""
    return Field(None, ge=1, description=description)


def _within(low: float, high: float, unit: str, why: str) -> AfterValidator:
    """A check that a value (None passes) lies in ``[low, high]``, its message saying why the bound is there."""

    def check(value):
        if value is not None and not low <= value <= high:
            raise ValueError(f"must lie in [{low:g}, {high:g}] {unit} ({why}); got {value!r}")
        return value

    return AfterValidator(check)


#: a joint displacement the loop makes on its own, rad, bounded by :data:`JOINT_STEP_RAD_RANGE`
_JointStep = _within(*JOINT_STEP_RAD_RANGE, "rad", "the Jacobian is a feature change divided by a joint step")


def _joint_step(default: float | None, description: str) -> Any:
    """The field of a joint displacement the loop makes on its own (its type carries :data:`_JointStep`)."""
    low, high = JOINT_STEP_RAD_RANGE
    return Field(default, description=f"{description}; in [{low:g}, {high:g}] rad")


class ScenarioConfig(_Model):
    """Where the target is and where the camera must go.

    The desired camera pose is given in the initial camera frame: rotate by
    ``rotation_deg`` (scipy ``'xyz'`` Euler angles, degrees) about the camera
    centre (``pivot = "camera"``) or about the target centroid
    (``pivot = "target"``), then translate by ``translation_m`` (expressed in
    the initial camera frame; +z points toward the target).

    The target is ``points_m`` (``target = "markers"``) or a tag target placed
    ``target_distance_m`` ahead of the initial camera. With ``mount =
    "eye-to-hand"`` the camera stays fixed and the robot carries the target:
    the same rotation, translation and pivot, in the camera frame, then move
    the target (about its centroid with ``pivot = "target"``), and a run is
    evaluated by the target's pose error.
    """

    rotation_deg: tuple[float, float, float] = Field(
        (0.0, 0.0, 0.0),
        description="rotation of the desired camera from the initial one: scipy 'xyz' Euler angles (extrinsic, about "
        "the initial camera's x, then y, then z axis), degrees, each in [-180, 180] (rejected beyond, not "
        "normalised)",
    )
    translation_m: tuple[float, float, float] = Field(
        (0.0, 0.0, 0.0),
        description="translation of the desired camera centre, in the initial camera frame (x right, y down, z along "
        "the optical axis toward the target), metres; applied after the rotation",
    )
    pivot: Literal["camera", "target"] = Field(
        "camera",
        description="centre of the rotation: the initial camera centre, or the centroid of the target points",
    )
    points_m: tuple[tuple[float, float, float], ...] | None = Field(
        default=None,
        description="target points (N, 3) in the initial camera frame, metres; default: built-in 6-point set "
        "(target = 'markers' only)",
    )
    # ---------------------------------------------------------------- the target
    target: Literal["markers", "tag-board", "tag-box", "tag-angled"] = Field(
        "markers",
        description="what the camera looks at: 'markers', the points of points_m (grey spheres to an image "
        "camera); 'tag-board' (a flat board of AprilTags), 'tag-box' (tags on three faces of a box) or "
        "'tag-angled' (two boards hinged like a book), whose points are the tags' corners with the ids "
        "4 * tag_id + corner",
    )
    target_params: dict[str, Any] = Field(
        default_factory=dict,
        description="a tag target's own parameters (rows, cols, tag_size_m, box_size_m, faces, fold_deg, "
        "first_id, dictionary, ...), passed to its builder; empty for the builder's defaults",
    )
    target_distance_m: float = Field(
        0.8,
        gt=0,
        le=100,
        description="a tag target's points' centroid, straight ahead of the initial camera, metres",
    )
    target_turn_deg: tuple[float, float, float] = Field(
        (0.0, 0.0, 0.0),
        description="a tag target's orientation in the initial camera frame, scipy 'xyz' Euler angles about its "
        "centroid, degrees, each in [-180, 180]: zero shows a board upright from the front, (45, 35, 0) a box's "
        "front, right and top faces about equally",
    )
    # ---------------------------------------------------------------- where the camera is
    mount: Literal["eye-in-hand", "eye-to-hand"] = Field(
        "eye-in-hand",
        description="'eye-in-hand': the robot carries the camera and the target stands in the world; "
        "'eye-to-hand': the camera stands in the world and the robot carries the target in its hand (the frame "
        "of the robot's camera mount), and rotation_deg, translation_m and pivot move the target instead (see "
        "docs/lab.md)",
    )
    hand_offset_m: float = Field(
        0.1,
        gt=0,
        le=10,
        description="eye-to-hand, no camera_pose_world: the target's centroid sits this far along the hand "
        "frame's z axis, metres, and the camera looks back at it along that axis",
    )
    camera_pose_world: tuple[tuple[float, float, float], tuple[float, float, float]] | None = Field(
        None,
        description="eye-to-hand: the fixed camera's pose in the world (the robot's base frame) as (position in "
        "metres, scipy 'xyz' Euler angles in degrees); the target is then placed in its view as in eye-in-hand "
        "and held rigidly by the hand from the start. Default: the camera that sees the target that way with the "
        "target's centroid hand_offset_m ahead of the hand",
    )

    @field_validator("target_turn_deg")
    @classmethod
    def _check_turn(cls, value):
        outside = next((a for a in value if not -180.0 <= a <= 180.0), None)
        if outside is not None:
            raise ValueError(f"every angle must lie in [-180, 180] degrees; got {outside!r}")
        return value

    @model_validator(mode="after")
    def _check_target(self):
        if self.target == "markers" and self.target_params:
            raise ValueError(
                f"target_params ({', '.join(sorted(self.target_params))}) are a tag target's; target is 'markers': "
                "set target to 'tag-board', 'tag-box' or 'tag-angled', or remove target_params"
            )
        if self.target != "markers" and self.points_m is not None:
            raise ValueError(
                f"points_m are the markers' points; target is {self.target!r}, whose points are its tags' corners: "
                "remove points_m or set target = 'markers'"
            )
        if self.mount == "eye-in-hand" and self.camera_pose_world is not None:
            raise ValueError(
                "camera_pose_world places a camera fixed in the world; mount is 'eye-in-hand', where the robot "
                "carries it: set mount = 'eye-to-hand' or remove camera_pose_world"
            )
        return self

    @field_validator("rotation_deg")
    @classmethod
    def _check_rotation(cls, value):
        outside = next((a for a in value if not -180.0 <= a <= 180.0), None)
        if outside is not None:
            raise ValueError(f"every angle must lie in [-180, 180] degrees; got {outside!r}")
        return value

    @field_validator("points_m")
    @classmethod
    def _check_points(cls, value):
        if value is None:
            return value
        pts = np.asarray(value, dtype=float)
        if pts.ndim != 2 or pts.shape[0] < 4:
            raise ValueError(f"expected at least 4 points of shape (N, 3), got shape {pts.shape}")
        if not np.all(np.isfinite(pts)):
            raise ValueError("points must be finite")
        if np.any(pts[:, 2] <= 0):
            raise ValueError("every point must lie in front of the initial camera (z > 0)")
        return value


class RunConfig(_Model):
    """How the servo loop runs and when it stops."""

    max_iterations: int = Field(
        1000, gt=0, le=MAX_ITERATIONS, description=f"steps of the loop at most (1 to {MAX_ITERATIONS:,})"
    )
    seed: int = Field(0, ge=0, description="seed of every random draw of the run (noise, outliers, samples)")
    dt_s: Annotated[float, _within(*DT_S_RANGE, "seconds", "every command is a velocity over the period")] = Field(
        1.0,
        description=f"control period, seconds, in [{DT_S_RANGE[0]:g}, {DT_S_RANGE[1]:g}]: every command is a velocity "
        "(rad/s) held over it, so a period near zero would scale commands without bound; gains are per second "
        "(a proportional gain lambda in 1/s moves lambda dt of the error per step); in continuous mode the "
        "camera's nominal frame period",
    )
    tolerance_px: float | None = Field(
        None,
        gt=0,
        le=1e4,
        description="converged when every point of the mean of the last settle_steps views is within this of its "
        "goal; default: 0.01 px without image noise, else from the noise measured at teaching",
    )
    settle_steps: int | None = _count_set_by_noise(
        "views averaged by the convergence test; default: 1 without image noise, else 10"
    )
    noise_frames: int = Field(
        10,
        ge=0,
        description="frames taken standing still at the start to measure the image noise (0: assume none); the "
        "measured noise sets every setting below left at its default",
    )
    noise_dither_pairs: int = Field(
        10,
        ge=0,
        description="pairs of opposite small joint displacements at the start whose views measure the image errors "
        "that depend on the pose and that still frames do not show (rendering, pixel quantization); 0: none",
    )
    noise_dither_rad: Annotated[float, _JointStep] = _joint_step(
        0.002, "displacement of every joint in each dithered view, rad (a pixel or two of image motion)"
    )
    diverge_factor: float = Field(
        50.0, gt=1, le=1e12, description="diverged when the feature error exceeds this times its initial value"
    )
    exploration_step_rad: Annotated[float | None, _JointStep] = _joint_step(
        None,
        "joint displacement of each orthogonal exploratory motion, rad (the Jacobian is a feature change divided by "
        "it); default: 1e-3 rad (the paper's small motion) without image noise, else 0.1 rad per px of noise, at "
        "most 0.05 rad",
    )
    exploration: Literal["central", "forward"] = Field(
        "central", description="finite differences of the exploratory motions: forward (eq. 8) or central"
    )
    exploration_frames: int | None = _count_set_by_noise(
        "frames averaged at every exploratory pose (pixel noise falls as 1/sqrt(frames)); default: 1 without image "
        "noise, else 10"
    )
    teach_frames: int | None = _count_set_by_noise(
        "frames averaged (robustly) for each teaching view (initial, desired, auxiliary), standing still; default: 1 "
        "without image noise, else enough to bring the noise of the average to 0.035 px (at most 1000)"
    )
    teach_baseline_rad: float = Field(
        0.05,
        ge=0,
        le=JOINT_STEP_RAD_RANGE[1],
        description="joint displacement of the auxiliary teaching views about the desired configuration (0: none)",
    )
    max_explorations: int | None = Field(
        None,
        ge=1,
        description="exploration episodes a run may spend in the loop, the first one included; later requests "
        "of the estimator are declined (and counted); none: no cap",
    )
    explore_on_stall_steps: int | None = Field(
        40,
        ge=1,
        description="re-measure the Jacobian by exploratory motions when the feature error has not fallen 5 % "
        "below its best for this many steps (a stall: the estimate no longer points the way); 'none': never",
    )
    explore_on_error_growth: bool = Field(
        False, description="re-measure the Jacobian by exploratory motions whenever the feature error grows"
    )
    goal_jacobian_px: float | None = Field(
        10.0,
        gt=0,
        description="with image noise that changes between frames, within this image error of the final goal the "
        "law's Jacobian is blended linearly towards J_desired (measured at the goal at teaching, from averaged "
        "frames), entirely at the tolerance: near the goal the steps are small and the online estimate's samples "
        "mostly noise; 'none': never",
    )
    whiten_features: bool = Field(
        True,
        description="with image noise, the loop works in feature coordinates whitened by the feature noise "
        "covariance measured at teaching: the Moore-Penrose law on them is the minimum-variance law",
    )
    path: Literal["none", "image-spiral"] = Field(
        "none",
        description=(
            "'none': servo straight to s_desired (the paper's law); 'image-spiral': servo through "
            "intermediate goals, the features of virtual views in which every point spirals from its "
            "initial to its desired position about the fixed point of the views' 2D similarity"
        ),
    )
    path_step_px: float = Field(10.0, gt=0, description="largest image motion of any point between intermediate goals")
    path_gate_px: float = Field(
        20.0, gt=0, description="the next intermediate goal is set once every point is this close to the current one"
    )
    record_jacobian: bool = Field(False, description="keep the Jacobian used at every step in the record (J)")
    record_reference_jacobian: bool = Field(
        False, description="measure the reference Jacobian (eq. 7-8) each step and record nu (eq. 9)"
    )
    progress: bool = Field(True, description="show progress on a terminal")
    # ---------------------------------------------------------------- time
    mode: Literal["look-then-move", "continuous"] = Field(
        "look-then-move",
        description="'look-then-move': every command is a velocity held for run.dt_s seconds before the next "
        "look (the paper's loop); 'continuous': a velocity command per camera frame, held for the measured "
        "period between the timestamps of the last two observations (within [1/4, 4] times run.dt_s, which is "
        "then the camera's nominal period; run.dt_s itself where the camera gives no timestamps, as the "
        "record's timing says). Gains are per second either way: a proportional gain lambda, 1/s, closes "
        "lambda times the error per second, so with dt_s = 1/30 it takes 30 times the steps",
    )
    # ---------------------------------------------------------------- safety
    max_joint_step_rad: Annotated[float | None, _within(1e-9, 10.0, "rad", "a joint change per command")] = Field(
        None,
        description="largest change of any joint per command, rad (the velocity times its period): a command "
        "that would exceed it is scaled down, every joint by the same factor so that its direction is kept, as "
        "an arm controller does; moves of the servo's own (teaching, exploration) are split into steps within "
        "it; 'none': no bound beyond the control law's",
    )
    joint_box_rad: tuple[tuple[float, float], ...] | None = Field(
        None,
        description="(n, 2) lower and upper position of every joint, rad, that the arm may not leave: a command "
        "that would take a joint outside ends the run with the status joint_limit, naming the joint, before the "
        "robot moves; 'none': the robot's joint limits alone",
    )
    max_exploration_amplitude_rad: Annotated[
        float | None, _within(*JOINT_STEP_RAD_RANGE, "rad", "a displacement of the servo's own motions")
    ] = Field(
        None,
        description="largest displacement of any joint, rad, in a motion the servo makes on its own (exploratory "
        "motions, dithered views, the auxiliary teaching views): a config asking for more is refused, and a "
        "motion beyond it (an exploration step the measured noise sets) ends the run with the status "
        "safety_limit before the robot moves; 'none': no bound",
    )
    watchdog_s: float | None = Field(
        None,
        gt=0,
        le=DT_S_RANGE[1],
        description="the camera must deliver a fresh frame (a new Observation.timestamp_s) within this many "
        "seconds, of the wall clock or of the commands sent since the last fresh frame, whichever is longer; "
        "else the robot stops and the run ends with the status stale_frames. Frames without a timestamp count "
        "as fresh. 'none': no watchdog",
    )

    @field_validator("joint_box_rad")
    @classmethod
    def _check_box(cls, value):
        if value is None:
            return value
        for k, row in enumerate(value, start=1):
            if len(row) != 2 or not row[0] < row[1]:
                raise ValueError(f"joint {k}: expected (lower, upper) with lower < upper, rad; got {tuple(row)}")
        return value

    @model_validator(mode="after")
    def _check_amplitudes(self):
        cap = self.max_exploration_amplitude_rad
        if cap is None:
            return self
        asked = {"exploration_step_rad": self.exploration_step_rad, "teach_baseline_rad": self.teach_baseline_rad}
        if self.noise_dither_pairs:
            # a dithered view moves every joint by about noise_dither_rad: three spreads of it at most
            asked["noise_dither_rad (times 3, the largest displacement of a dithered view)"] = 3 * self.noise_dither_rad
        over = {k: v for k, v in asked.items() if v is not None and v > cap}
        if over:
            listed = ", ".join(f"{k} = {v:g} rad" for k, v in over.items())
            raise ValueError(f"max_exploration_amplitude_rad = {cap:g} rad is smaller than {listed}: lower those or "
                             "raise the bound")
        return self


class ComponentSpec(BaseModel):
    """One component table: ``name`` plus the component's own parameters."""

    model_config = ConfigDict(frozen=True, extra="allow")

    name: str

    @property
    def params(self) -> dict[str, Any]:
        return dict(self.model_extra or {})


class _PipelineFields(_Model):
    """A whole pipeline: one table per component (named for its kind's ``table`` in :data:`uvservo.kinds.KINDS`,
    in that order), then ``[scenario]`` and ``[run]``.

    Each component table is a :class:`ComponentSpec`: ``name`` plus the
    component's own parameters, validated when the component is built.
    """


#: built from the table of kinds, so that a kind added there is a table here
PipelineConfig: type[_PipelineFields] = create_model(
    "PipelineConfig",
    __base__=_PipelineFields,
    __module__=__name__,
    __doc__=_PipelineFields.__doc__,
    **{k.table: (ComponentSpec, ...) for k in KINDS},
    scenario=(ScenarioConfig, ScenarioConfig()),
    run=(RunConfig, RunConfig()),
)
assert tuple(PipelineConfig.model_fields)[: len(KINDS)] == tuple(k.table for k in KINDS)


class HealthConfig(ComponentConfig):
    """Health thresholds shared by every Jacobian estimator's config.

    The estimator passes them to :class:`uvservo.estimation.JacobianHealth`
    (``JacobianHealth.from_config(config)`` reads these four fields).
    """

    health_max_relative_error: float | None = Field(
        0.5,
        gt=0,
        description="re-explore when ||ds - J dq|| / ||ds|| of new samples exceeds this "
        "for health_patience consecutive samples; None disables the check",
    )
    health_patience: int = Field(3, ge=1, description="consecutive failing samples that trigger re-exploration")
    health_min_feature_step: float = Field(
        1e-9,
        ge=0,
        description="samples with ||ds|| at or below this (feature units) are too small to judge a prediction",
    )
    health_max_condition: float | None = Field(
        None,
        gt=1,
        description="re-explore when the condition number of the samples behind the estimate "
        "stays above this for health_patience samples; None disables the check",
    )
