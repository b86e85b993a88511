"""What the 3D view draws besides the robot's frame: the goals (Table II for the square) or
the reference path, and the robot's body (radius b, wheels at delta, Fig. 1)."""

from __future__ import annotations

import json
import math

import numpy as np
from foxglove.messages import (
    ArrowPrimitive,
    Color,
    CubePrimitive,
    CylinderPrimitive,
    LinePrimitive,
    Point3,
    Pose,
    SceneEntity,
    SceneUpdate,
    SpherePrimitive,
    Vector3,
)

from .sink import BASE, WORLD, yaw

__all__ = ["Scene", "scene_of"]

_GOAL = Color(r=0.95, g=0.55, b=0.1, a=1.0)
_PATH = Color(r=0.3, g=0.3, b=0.3, a=0.8)
_BODY = Color(r=0.2, g=0.45, b=0.9, a=0.6)
_WHEEL = Color(r=0.1, g=0.1, b=0.1, a=1.0)
_PATH_POINTS = 400  # samples of a reference path


def _pose(x: float, y: float, theta: float, z: float = 0.0) -> Pose:
    return Pose(position=Vector3(x=x, y=y, z=z), orientation=yaw(theta))


class Scene:
    """Goals ``(x, y, theta)`` [m, m, rad] and a path ``(x, y)`` polyline in ``world``, the
    robot's body in ``base_link``.

    Parameters
    ----------
    goals : sequence of (x, y, theta)
    path : sequence of (x, y)
    radius : float
        Centre to wheel contact, b [m].
    delta : float
        Wheel angle delta [rad] (Fig. 1).
    """

    def __init__(self, goals=(), path=(), radius: float = 0.1, delta: float = math.pi / 6):
        self.goals = [tuple(float(v) for v in g) for g in goals]
        self.path = [tuple(float(v) for v in p) for p in path]
        self.radius, self.delta = float(radius), float(delta)

    def as_meta(self) -> str:
        """The scene as JSON, for the MCAP's metadata record (:meth:`from_meta` reads it)."""
        return json.dumps({"goals": self.goals, "path": self.path, "radius": self.radius,
                           "delta": self.delta})

    @classmethod
    def from_meta(cls, text: str | None) -> Scene | None:
        """The scene of :meth:`as_meta`'s text (None: no scene)."""
        if not text:
            return None
        d = json.loads(text)
        return cls(d.get("goals", ()), d.get("path", ()), radius=d.get("radius", 0.1),
                   delta=d.get("delta", math.pi / 6))

    def _wheels(self):
        """A small block per wheel, along its rolling direction d_i (the columns of G, eqs.
        (7)-(9)), at b (d_y, -d_x): where a force along d_i turns the body by +b."""
        c, s_ = math.cos(self.delta), math.sin(self.delta)
        out = []
        for dx, dy in ((0.0, -1.0), (c, s_), (-c, s_)):
            x, y = self.radius * dy, -self.radius * dx
            out.append(CubePrimitive(pose=_pose(x, y, math.atan2(dy, dx), 0.03),
                                     size=Vector3(x=0.06, y=0.02, z=0.06), color=_WHEEL))
        return out

    def update(self, stamp) -> SceneUpdate:
        """The scene as one SceneUpdate, stamped ``stamp``."""
        entities = [SceneEntity(
            timestamp=stamp, frame_id=BASE, id="robot", frame_locked=True,
            cylinders=[CylinderPrimitive(pose=_pose(0.0, 0.0, 0.0, 0.04),
                                         size=Vector3(x=2 * self.radius, y=2 * self.radius,
                                                      z=0.06), color=_BODY),
                       ],
            cubes=self._wheels(),
            arrows=[ArrowPrimitive(pose=_pose(0.0, 0.0, 0.0, 0.08), shaft_length=self.radius,
                                   shaft_diameter=0.01, head_length=0.03, head_diameter=0.03,
                                   color=_WHEEL)])]
        if self.goals:
            entities.append(SceneEntity(
                timestamp=stamp, frame_id=WORLD, id="goals",
                spheres=[SpherePrimitive(pose=_pose(x, y, th), size=Vector3(x=0.04, y=0.04,
                                                                              z=0.04),
                                         color=_GOAL) for x, y, th in self.goals],
                arrows=[ArrowPrimitive(pose=_pose(x, y, th), shaft_length=0.1,
                                       shaft_diameter=0.01, head_length=0.04,
                                       head_diameter=0.03, color=_GOAL)
                        for x, y, th in self.goals]))
        if len(self.path) > 1:
            entities.append(SceneEntity(
                timestamp=stamp, frame_id=WORLD, id="path",
                lines=[LinePrimitive(thickness=0.01, color=_PATH,
                                     points=[Point3(x=x, y=y, z=0.0) for x, y in self.path])]))
        return SceneUpdate(entities=entities)


def scene_of(guidance, params) -> Scene:
    """The scene of a run: a :class:`~omnimpc.guidance.GoalGuidance`'s goals (and the legs
    between them), or a :class:`~omnimpc.guidance.PathGuidance`'s path sampled."""
    goals, path = (), ()
    if hasattr(guidance, "goals"):
        goals = [(g.x, g.y, g.theta) for g in guidance.goals]
        path = [guidance.start] + [(g[0], g[1]) for g in goals]
    elif hasattr(guidance, "path") and hasattr(guidance.path, "pose"):
        p = guidance.path
        t0 = float(getattr(p, "t", [0.0])[0]) if hasattr(p, "t") else 0.0
        path = [tuple(p.pose(t)[:2]) for t in np.linspace(t0, t0 + p.duration, _PATH_POINTS)]
    return Scene(goals, path, radius=params.b, delta=params.delta)
