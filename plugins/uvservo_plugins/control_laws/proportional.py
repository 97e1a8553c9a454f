"""The paper's proportional law (eq. 4-5) with the beta-blended Jacobian."""

from __future__ import annotations

import numpy as np
from typing import Literal

from pydantic import AliasChoices, Field, model_validator

from uvservo.config import ComponentConfig
from uvservo.errors import SingularJacobianError
from uvservo.interfaces import ControlLaw
from uvservo.math.control import (
    adaptive_gain, clamp_joint_limits, pseudo_inverse_solve, respect_joint_limits, saturate,
)

__all__ = ["ProportionalControlLaw", "ProportionalControlLawConfig"]


class ProportionalControlLawConfig(ComponentConfig):
    # `lambda` (the paper's, ViSP's and the Corke toolboxes' name) is accepted too; `gain` stays the name
    gain: float = Field(
        0.2,
        gt=0,
        validation_alias=AliasChoices("gain", "lambda"),
        description="lambda of eq. 5 (1/s); the gain at zero error when adaptive",
    )
    beta: float = Field(0.5, ge=0, le=1, description="weight of J_desired in eq. 4")
    pseudo_inverse: str = Field("moore-penrose", pattern="^(moore-penrose|damped)$")
    damping: float = Field(0.0, ge=0, description="Levenberg-Marquardt damping for pseudo_inverse='damped'")
    max_condition: float = Field(1e10, gt=1, description="an undamped J_beta worse conditioned than this is singular")
    max_joint_speed_rad_s: float = Field(0.5, gt=0, description="joint velocities are scaled down to this")
    joint_limit_margin_rad: float | None = Field(
        0.005,
        ge=0,
        description="commands are scaled so that no joint comes closer than this to a limit; None: leave it to the robot",
    )
    joint_limit_mode: Literal["clamp", "scale"] = Field(
        "clamp",
        description=(
            "near the margin: 'clamp' holds the joints that would cross it and re-solves the others for the same "
            "feature change; 'scale' shrinks the whole command"
        ),
    )
    adaptive: bool = Field(False, description="ViSP's adaptive gain")
    gain_at_infinity: float = Field(0.05, gt=0)
    slope_at_zero: float = Field(1.0, gt=0)

    @model_validator(mode="before")
    @classmethod
    def _one_name_for_the_gain(cls, data):
        if isinstance(data, dict) and "gain" in data and "lambda" in data:
            raise ValueError(
                f"give the gain as 'gain' or as its alias 'lambda', not both (got gain={data['gain']!r}, "
                f"lambda={data['lambda']!r}); to override a file's gain, --set control.gain=..."
            )
        return data

    @model_validator(mode="after")
    def _check(self):
        if self.pseudo_inverse == "damped" and self.damping == 0.0:
            raise ValueError("pseudo_inverse='damped' needs damping > 0")
        if self.adaptive and self.gain_at_infinity > self.gain:
            raise ValueError(
                f"adaptive gain needs gain_at_infinity <= gain, got {self.gain_at_infinity} > {self.gain}"
            )
        return self


class ProportionalControlLaw(ControlLaw):
    """``qdot = -lambda * pinv(beta J_d + (1 - beta) J) (s - s_d)``, saturated."""

    Config = ProportionalControlLawConfig
    #: the blended Jacobian of the last command, for the joint-limit clamping
    _J_beta: np.ndarray | None = None

    def velocity(self, s, s_desired, J, J_desired):
        c = self.config
        s = np.asarray(s, float)
        s_desired = np.asarray(s_desired, float)
        J = np.asarray(J, float)
        if s.shape != s_desired.shape or s.ndim != 1:
            raise ValueError(f"s and s_desired must be (M,) of one shape, got {s.shape} and {s_desired.shape}")
        if J.ndim != 2 or J.shape[0] != s.shape[0]:
            raise ValueError(f"J must have shape ({s.shape[0]}, n), got {J.shape}")
        beta = c.beta
        if beta > 0:
            if J_desired is None:
                raise SingularJacobianError(f"beta = {beta} needs J_desired, but none was measured")
            J_beta = c.beta * np.asarray(J_desired, float) + (1.0 - c.beta) * J
        else:
            J_beta = J
        e = s - s_desired
        lam = adaptive_gain(float(np.max(np.abs(e))), c.gain, c.gain_at_infinity, c.slope_at_zero) if c.adaptive else c.gain
        damping = c.damping if c.pseudo_inverse == "damped" else 0.0
        qdot = -lam * pseudo_inverse_solve(J_beta, e, damping, c.max_condition)
        self._J_beta = J_beta
        return saturate(qdot, c.max_joint_speed_rad_s)

    def constrain(self, q, qdot, joint_limits, dt):
        c = self.config
        margin = c.joint_limit_margin_rad
        if margin is None:
            return qdot
        q, qdot, joint_limits = np.asarray(q, float), np.asarray(qdot, float), np.asarray(joint_limits, float)
        J_beta = self._J_beta
        if c.joint_limit_mode == "clamp" and J_beta is not None and J_beta.shape[1] == qdot.size:
            damping = c.damping if c.pseudo_inverse == "damped" else 0.0
            return clamp_joint_limits(
                q, qdot, joint_limits, dt, margin, J_beta, damping, c.max_condition, max_speed=c.max_joint_speed_rad_s
            )
        return respect_joint_limits(q, qdot, joint_limits, dt, margin)

    def reset(self):
        self._J_beta = None
