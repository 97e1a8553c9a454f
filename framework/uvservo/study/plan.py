"""A sweep's plan: its methods assembled, its scenarios drawn, and the trials (part of :mod:`uvservo.study`).

A **trial** is one (scenario, condition, method); its ID is
``s<scenario>-c<condition>-<method>`` (``s00012-c0-trifocal``), its index its
place in the sweep's order (scenarios outermost, then conditions, then
methods).

Determinism: the scenarios are drawn once, by
:func:`uvservo.math.goals.sample_goals` with the sweep's ``seed``; each
trial's ``run.seed`` is :func:`trial_seed` of the sweep's seed, the
scenario's index and the condition's index (the methods of one scenario and
condition see the same noise draw: a paired comparison). Nothing depends on
which process or machine runs a trial, so every executor gives the same rows.
"""

from __future__ import annotations

import hashlib
import json
import os
import shlex
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np

from uvservo.config import apply_overrides, parse_config, read_toml
from uvservo.errors import ConfigError, RegistryError
from uvservo.study.compare import assemble
from uvservo.study.core import Job
from uvservo.study.spec import SweepSpec, parse_sweep

__all__ = ["trial_seed", "Trial", "Method", "Sweep", "load_sweep"]


def trial_seed(sweep_seed: int, scenario: int, condition: int) -> int:
    """The ``run.seed`` of a trial: from the sweep's seed and the scenario's and condition's indices, in [0, 2**32).

    Independent of the method (methods are compared on the same draws) and of
    whatever runs the trial.
    """
    return int(np.random.SeedSequence([sweep_seed, scenario, condition]).generate_state(1, np.uint32)[0])


def _exact(x: float) -> str:
    return repr(float(x))


@dataclass(frozen=True)
class Trial:
    """One (scenario, condition, method) of a sweep.

    Attributes
    ----------
    id : ``s<scenario, 5 digits>-c<condition>-<method>``
    index : place in the sweep's order
    scenario, condition : indices
    method : method name
    seed : the trial's ``run.seed``
    rotation_deg : (3,) scipy ``'xyz'`` Euler angles of the goal, degrees
    translation_m : (3,) goal translation in the initial camera frame, metres
    pivot : ``"camera"`` or ``"target"``
    roll_deg, tilt_deg, tilt_axis_deg : how the goal was drawn, degrees
    noise_std_px, outlier_fraction : the condition (None: not set by the sweep)
    """

    id: str
    index: int
    scenario: int
    condition: int
    method: str
    seed: int
    rotation_deg: tuple[float, float, float]
    translation_m: tuple[float, float, float]
    pivot: str
    roll_deg: float
    tilt_deg: float
    tilt_axis_deg: float
    noise_std_px: float | None = None
    outlier_fraction: float | None = None

    def overrides(self) -> list[str]:
        """The trial's ``--set`` items over its method's config: scenario, seed, condition (floats exact)."""
        out = [
            "scenario.rotation_deg=[" + ",".join(_exact(v) for v in self.rotation_deg) + "]",
            "scenario.translation_m=[" + ",".join(_exact(v) for v in self.translation_m) + "]",
            f"scenario.pivot={self.pivot}",
            f"run.seed={self.seed}",
        ]
        if self.noise_std_px is not None:
            out.append(f"camera.noise_std_px={_exact(self.noise_std_px)}")
        if self.outlier_fraction is not None:
            out.append(f"camera.outlier_fraction={_exact(self.outlier_fraction)}")
        return out


@dataclass(frozen=True)
class Method:
    """A method, assembled: its config mapping without the trial's keys.

    Attributes
    ----------
    name : its name in the sweep file
    data : the pipeline config mapping (the base's scenario, ``run.progress = false``)
    config_path : the file its components come from (the method's ``config``, else the base)
    set : its ``--set`` overrides
    dropped : parameters dropped because a renamed component does not take them
    description : its line in the sweep file
    """

    name: str
    data: dict[str, Any]
    config_path: Path
    set: tuple[str, ...]
    dropped: tuple[str, ...]
    description: str = ""

    @cached_property
    def hash(self) -> str:
        """A hash of :attr:`data`."""
        return hashlib.sha256(json.dumps(self.data, sort_keys=True, default=str).encode()).hexdigest()


def _camera_view(data: dict[str, Any]) -> tuple[float | None, tuple[int, int] | None]:
    """Focal length and image size of the config's camera, defaults filled in (None where it has none)."""
    from uvservo.registry import default_registry

    cam = dict(data.get("camera") or {})
    name = cam.pop("name", None)
    if not isinstance(name, str):
        return None, None
    try:
        config = default_registry().load("cameras", name).Config(**cam)
    except Exception:  # reported properly when the method is built
        return None, None
    f = getattr(config, "focal_length_px", None)
    w, h = getattr(config, "image_width_px", None), getattr(config, "image_height_px", None)
    return f, ((int(w), int(h)) if w and h else None)


class Sweep:
    """A validated sweep file, its methods assembled and its scenarios drawn.

    Parameters
    ----------
    spec : the validated file
    path : where it was read from; relative paths in it are relative to its directory

    Raises
    ------
    ConfigError
        A missing or invalid base or method config, or scenarios that cannot
        be drawn in view.
    """

    def __init__(self, spec: SweepSpec, path: str | Path):
        from uvservo.math.goals import sample_goals

        self.spec, self.path = spec, Path(path)
        root = self.path.parent
        self.base_path = Path(os.path.normpath(root / spec.base))
        self.base = read_toml(self.base_path, "Base config (base)")
        self.methods: dict[str, Method] = {}
        for name, m in spec.methods.items():
            cfg = Path(os.path.normpath(root / m.config)) if m.config else self.base_path
            pipe = read_toml(cfg, f"Config of method '{name}'") if m.config else None
            try:
                data, dropped = assemble(self.base, m.set, pipe)
            except (ConfigError, RegistryError) as err:
                raise type(err)(f"sweep '{self.path}', method '{name}': {err}") from None
            data = apply_overrides(data, ["run.progress=false"])
            self.methods[name] = Method(name, data, cfg, tuple(m.set), tuple(dropped), m.description)
        sc = spec.scenarios
        f, size = _camera_view(self.base)
        self.focal_length_px = sc.focal_length_px or f or 800.0
        self.image_size_px = tuple(sc.image_size_px or size or (1000, 1000))
        points = (self.base.get("scenario") or {}).get("points_m")
        try:
            self.goals = sample_goals(
                sc.count,
                spec.seed,
                max_roll_deg=sc.roll_deg[1],
                min_roll_deg=sc.roll_deg[0],
                max_tilt_deg=sc.tilt_deg[1],
                min_tilt_deg=sc.tilt_deg[0],
                translation_box_m=np.asarray(sc.translation_m, dtype=float),
                pivot=sc.pivot,
                points_m=points,
                focal_length_px=self.focal_length_px,
                image_size_px=self.image_size_px,
                margin_px=sc.margin_px,
                min_depth_m=sc.min_depth_m,
                max_attempts=sc.max_attempts,
            )
        except ValueError as err:
            raise ConfigError(f"sweep '{self.path}', [scenarios]: {err}") from None
        cond = spec.conditions
        noise = cond.noise_std_px if cond.noise_std_px is not None else (None,)
        outliers = cond.outlier_fraction if cond.outlier_fraction is not None else (None,)
        self.conditions: list[tuple[float | None, float | None]] = [(n, o) for n in noise for o in outliers]
        self._trials: list[Trial] | None = None

    # ------------------------------------------------------------ trials
    def trials(self) -> list[Trial]:
        """Every trial, in the sweep's order."""
        if self._trials is None:
            g, out = self.goals, []
            names = list(self.methods)
            for s in range(len(g)):
                for c, (noise, outliers) in enumerate(self.conditions):
                    seed = trial_seed(self.spec.seed, s, c)
                    for m, name in enumerate(names):
                        out.append(
                            Trial(
                                id=f"s{s:05d}-c{c}-{name}",
                                index=(s * len(self.conditions) + c) * len(names) + m,
                                scenario=s,
                                condition=c,
                                method=name,
                                seed=seed,
                                rotation_deg=tuple(float(v) for v in g.rotation_deg[s]),
                                translation_m=tuple(float(v) for v in g.translation_m[s]),
                                pivot=g.pivot,
                                roll_deg=float(g.roll_deg[s]),
                                tilt_deg=float(g.tilt_deg[s]),
                                tilt_axis_deg=float(g.tilt_axis_deg[s]),
                                noise_std_px=noise,
                                outlier_fraction=outliers,
                            )
                        )
            self._trials = out
        return self._trials

    def trial(self, trial_id: str) -> Trial:
        """The trial named ``trial_id`` (``s00012-c0-trifocal``); ConfigError naming the valid form if none."""
        for t in self.trials():
            if t.id == trial_id:
                return t
        examples = ", ".join(t.id for t in self.trials()[:3])
        raise ConfigError(
            f"sweep '{self.path}' has no trial '{trial_id}': expected s<scenario>-c<condition>-<method> with scenario "
            f"< {len(self.goals)}, condition < {len(self.conditions)}, method one of {', '.join(self.methods)} "
            f"(e.g. {examples})"
        )

    def trial_data(self, trial: Trial) -> dict[str, Any]:
        """The pipeline config mapping of ``trial``."""
        return apply_overrides(self.methods[trial.method].data, trial.overrides())

    def job(self, trial: Trial, records: bool = False) -> Job:
        """What runs ``trial``: its method's config with the trial's overrides, tagged with the trial."""
        return Job(self.methods[trial.method].data, tuple(trial.overrides()), trial.id, {"trial": trial.id}, records,
                   f"config of trial {trial.id}")

    def config_hash(self, trial: Trial) -> str:
        """A hash of everything that decides ``trial``'s result: its method's config and its own keys."""
        text = self.methods[trial.method].hash + "\n" + "\n".join(trial.overrides())
        return hashlib.sha256(text.encode()).hexdigest()[:20]

    def condition_label(self, c: int) -> str:
        noise, outliers = self.conditions[c]
        parts = []
        if noise is not None:
            parts.append(f"noise {noise:g} px")
        if outliers is not None:
            parts.append(f"outliers {outliers:g}")
        return ", ".join(parts) or "as configured"

    def validate(self) -> None:
        """Build every method's pipeline under every condition on the first scenario.

        Raises
        ------
        ConfigError, RegistryError
            Naming the method and condition, and the bad key.
        """
        from uvservo.pipeline import Pipeline

        if not len(self.goals):
            return
        by_key = {(t.condition, t.method): t for t in self.trials() if t.scenario == 0}
        for (c, name), t in by_key.items():
            where = f"method '{name}'" + (f" under condition {c} ({self.condition_label(c)})" if len(self.conditions) > 1 or self.conditions[0] != (None, None) else "")
            try:
                Pipeline.from_config(parse_config(self.trial_data(t), source=f"config of {where}"))
            except (ConfigError, RegistryError) as err:
                raise type(err)(f"sweep '{self.path}', {where}:\n{err}") from None

    def command(self, trial: Trial, out: str | Path | None = None) -> str:
        """A ``uvservo run`` command line that runs ``trial`` exactly as the sweep does.

        It names the method's config file with its ``--set`` overrides when
        that gives the trial's config; otherwise (the method dropped keys, or
        its file's scenario differs from the base's) it names
        ``out/methods/<method>.toml``, which :func:`uvservo.study.sweep.run_sweep` writes.
        """
        method = self.methods[trial.method]
        sets = [*method.set, *trial.overrides()]
        target = self.trial_data(trial)
        try:
            plain = apply_overrides(read_toml(method.config_path), [*sets, "run.progress=false"])
        except ConfigError:
            plain = None
        if plain == target:
            path = method.config_path
        else:
            path = Path(out if out is not None else "OUT") / "methods" / f"{method.name}.toml"
            sets = trial.overrides()
        return shlex.join(["uvservo", "run", str(path), *[a for s in sets for a in ("--set", s)]])


def load_sweep(path: str | Path) -> "Sweep":
    """Read, validate and assemble the sweep file at ``path`` (see :class:`Sweep`)."""
    path = Path(path)
    spec = parse_sweep(read_toml(path, "Sweep file"), source=f"sweep file '{path}'")
    return Sweep(spec, path)


