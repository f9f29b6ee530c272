"""The watched body behind one interface: where its model comes from, which bodies stand for
it, the point the camera bot circles, its actuators and its sensors.

A :class:`Subject` is a value: :data:`SUBJECTS` holds the registered ones by name
(``looking subjects`` lists them), and :func:`mjcf_subject` makes one from any MJCF file
(``--env.subject-mjcf PATH --env.subject-center-body NAME``). :func:`subject_for` picks the
one an :class:`~looking.config.EnvConfig` names. The scene (:mod:`looking.env.scene`) composes
the subject with the box, the camera bot, the lights and the occluder; nothing else in the
package knows which body it is.

What every subject's model must satisfy once :attr:`Subject.load` has prepared it:

- every actuator has a control range (the Perlin driver moves it inside that range, whatever
  its kind: a position servo follows a smooth random target, a motor a smooth random torque);
- every joint that the registry names has a JOINTPOS sensor;
- nothing in it is free to fall: a free-floating root is held in place (its free joint removed)
  so that the body writhes where it stands, as the paper's hand does on its fixed forearm.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

from looking.env.subjects.base import HINGE_OR_SLIDE, Subject, default_positions, package_dir  # noqa: F401 (the interface)
from looking.env.subjects.fetch import FETCH_GRIPPER
from looking.env.subjects.humanoid import HUMANOID
from looking.env.subjects.mjcf import mjcf_subject
from looking.env.subjects.shadow_hand import SHADOW_HAND
from looking.errors import ConfigError

#: Registered subjects by name; ``shadow_hand`` (the paper's) first.
SUBJECTS: dict[str, Subject] = {s.name: s for s in (SHADOW_HAND, FETCH_GRIPPER, HUMANOID)}


def with_default_targets(cfg: Any) -> Any:
    """``cfg`` (an EnvConfig) with its subject's own targets where it names a subject other
    than the hand and keeps the default targets (the paper's five are the hand's sensors): what
    the command line does, so that ``--env.subject humanoid`` needs no ``--env.target-sensors``."""
    from looking.config import PAPER_TARGETS

    if cfg.target_sensors == PAPER_TARGETS and (cfg.subject != "shadow_hand" or cfg.subject_mjcf is not None):
        return dataclasses.replace(cfg, target_sensors=subject_for(cfg).targets)
    return cfg


def subject_for(cfg: object) -> Subject:
    """The subject an EnvConfig names: its ``subject_mjcf`` file if set, else the registered
    ``subject``."""
    mjcf = getattr(cfg, "subject_mjcf", None)
    if mjcf is not None:
        return _cached_mjcf(str(mjcf), getattr(cfg, "subject_center_body", "") or "")
    name = getattr(cfg, "subject", "shadow_hand")
    if name not in SUBJECTS:
        raise ConfigError(f"EnvConfig.subject={name!r} is unknown; registered: {', '.join(SUBJECTS)} (`looking subjects`), or give --env.subject-mjcf")
    return SUBJECTS[name]


_MJCF_CACHE: dict[tuple[str, str, float], Subject] = {}


def _cached_mjcf(path: str, center_body: str) -> Subject:
    try:
        stamp = Path(path).expanduser().stat().st_mtime
    except OSError:
        stamp = -1.0
    key = (path, center_body, stamp)
    if key not in _MJCF_CACHE:
        _MJCF_CACHE[key] = mjcf_subject(path, center_body)
    return _MJCF_CACHE[key]
