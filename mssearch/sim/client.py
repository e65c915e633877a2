"""The one physics handle: a PyBullet client of its own per world, never the global client.

Everything that touches physics receives a :class:`Physics`; its ``p`` attribute is a
``pybullet_utils.bullet_client.BulletClient`` that passes this client's id to every call.
"""

from __future__ import annotations

import contextlib
import os
import sys
from collections.abc import Iterator, Sequence
from pathlib import Path


@contextlib.contextmanager
def _quiet_stdout(stream: int = 1) -> Iterator[None]:
    """Silence what PyBullet prints from C on file descriptor ``stream`` (1: the 'argv[0]=' of every connect, a
    URDF parser's errors; 2: the build time its import prints)."""
    sys.stdout.flush()
    sys.stderr.flush()
    try:
        saved = os.dup(stream)
    except OSError:
        yield
        return
    with open(os.devnull, "w") as devnull:
        os.dup2(devnull.fileno(), stream)
        try:
            yield
        finally:
            os.dup2(saved, stream)
            os.close(saved)


with _quiet_stdout(2):
    import pybullet
import pybullet_data  # noqa: E402
from pybullet_utils.bullet_client import BulletClient  # noqa: E402

from mssearch.sim.objects import ObjectKind, ObjectSetError, ellipsoid_mesh  # noqa: E402

DATA_PATH = Path(pybullet_data.getDataPath())
_SHAPES = {
    "box": pybullet.GEOM_BOX,
    "cylinder": pybullet.GEOM_CYLINDER,
    "sphere": pybullet.GEOM_SPHERE,
    "capsule": pybullet.GEOM_CAPSULE,
}


class Physics:
    """A PyBullet client (DIRECT, or GUI when ``gui``) with helpers to build static and compound bodies."""

    def __init__(self, gui: bool = False, time_step: float = 1.0 / 240.0) -> None:
        with _quiet_stdout():
            self.p = BulletClient(connection_mode=pybullet.GUI if gui else pybullet.DIRECT)
        self.gui = gui
        self.time_step = time_step
        self.p.setAdditionalSearchPath(str(DATA_PATH))
        if gui:
            self.p.configureDebugVisualizer(pybullet.COV_ENABLE_GUI, 0)

    def reset(self) -> None:
        """Empty the world (``resetSimulation``: flat memory across episodes, unlike ``removeBody``)."""
        self.p.resetSimulation()
        self.p.setGravity(0, 0, -9.81)
        self.p.setTimeStep(self.time_step)

    def set_solver_iterations(self, iterations: int) -> None:
        self.p.setPhysicsEngineParameter(numSolverIterations=iterations)

    def step(self) -> None:
        self.p.stepSimulation()

    def close(self) -> None:
        try:
            self.p.disconnect()
        except pybullet.error:
            pass

    def static_boxes(self, boxes: Sequence[tuple[Sequence[float], Sequence[float]]], color: Sequence[float]) -> int:
        """One fixed body made of boxes, each ``(centre xyz, full size xyz)`` in the world (m)."""
        halves = [[s / 2.0 for s in size] for _, size in boxes]
        centres = [list(centre) for centre, _ in boxes]
        collision = self.p.createCollisionShapeArray(
            shapeTypes=[pybullet.GEOM_BOX] * len(boxes), halfExtents=halves, collisionFramePositions=centres
        )
        visual = self.p.createVisualShapeArray(
            shapeTypes=[pybullet.GEOM_BOX] * len(boxes), halfExtents=halves, visualFramePositions=centres
        )
        body = self.p.createMultiBody(0.0, collision, visual, [0, 0, 0])
        self.p.changeVisualShape(body, -1, rgbaColor=list(color))
        return body

    def visual_box(self, centre: Sequence[float], size: Sequence[float], color: Sequence[float]) -> int:
        """A box that is seen but not touched (e.g. the marked drop region)."""
        visual = self.p.createVisualShape(pybullet.GEOM_BOX, halfExtents=[s / 2.0 for s in size], rgbaColor=list(color))
        return self.p.createMultiBody(0.0, -1, visual, list(centre))

    def create_compound(
        self, kind: ObjectKind, position: Sequence[float], orientation: Sequence[float], scale: float
    ) -> int:
        """A dynamic single-link body from a built-in kind's convex parts, scaled by ``scale``.

        Primitive parts become one compound shape; an ellipsoid (a kind's only part) becomes a convex mesh.
        """
        if kind.parts[0].shape == "ellipsoid":
            vertices, indices = ellipsoid_mesh([s * scale for s in kind.parts[0].size])
            collision = self.p.createCollisionShape(pybullet.GEOM_MESH, vertices=vertices)
            visual = self.p.createVisualShape(pybullet.GEOM_MESH, vertices=vertices, indices=indices)
        else:
            arrays = dict(
                shapeTypes=[_SHAPES[part.shape] for part in kind.parts],
                radii=[part.size[0] * scale / 2.0 for part in kind.parts],
                halfExtents=[[s * scale / 2.0 for s in part.size] for part in kind.parts],
                lengths=[part.size[2] * scale for part in kind.parts],
            )
            frames = [[c * scale for c in part.position] for part in kind.parts]
            orientations = [list(part.orientation) for part in kind.parts]
            collision = self.p.createCollisionShapeArray(
                **arrays, collisionFramePositions=frames, collisionFrameOrientations=orientations
            )
            visual = self.p.createVisualShapeArray(
                **arrays, visualFramePositions=frames, visualFrameOrientations=orientations
            )
        body = self.p.createMultiBody(kind.mass, collision, visual, list(position), list(orientation))
        self.p.changeVisualShape(body, -1, rgbaColor=list(kind.color))
        return body

    def load_urdf_object(
        self, path: Path, position: Sequence[float], orientation: Sequence[float], scale: float, mass: float | None
    ) -> int:
        """Load an object URDF; a file that does not load raises ``ObjectSetError`` naming it."""
        try:
            with _quiet_stdout():  # the URDF parser's own error lines; the ObjectSetError names the file in one
                body = self.p.loadURDF(str(path), list(position), list(orientation), globalScaling=scale)
        except pybullet.error as error:
            raise ObjectSetError(f"{path} does not load as a URDF ({error})") from None
        if mass is not None:
            self.p.changeDynamics(body, -1, mass=mass)
        return body
