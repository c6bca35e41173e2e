"""The end-effector gizmo: one handle per connected client, in the XY plane for a planar arm, in x, y and z
for a spatial one.

Each client gets its own transform-controls node (client-scoped, same name
for everyone), so one person's drag never moves the handle under another
person's mouse. The drag phases go to :class:`~app._drag.HandOwnership`,
which decides who holds the hand. Between drags, the display thread keeps
every idle gizmo on the end-effector (:meth:`GizmoSet.follow`).
"""

from __future__ import annotations

import math
import threading

import numpy as np
import viser
from typing_extensions import assert_never

from app._drag import HandOwnership

GIZMO_NAME = "/hand_gizmo"
GIZMO_SCALE = 0.35  # [m] arrow length; large enough to grab at the default camera
GIZMO_Z = 0.0  # [m] the arm's plane

HAND_TAKEN_TITLE = "Someone else holds the arm"


def hand_taken_body(owner: int | None) -> str:
    """Why a refused drag is ignored, for the refused client."""
    who = "another viewer" if owner is None else f"viewer #{owner}"
    return (
        f"{who.capitalize()} is dragging the end-effector. The first person to "
        "grab it keeps it until they let go; your drag is ignored until then."
    )


class GizmoSet:
    """Per-client gizmos wired to a :class:`HandOwnership`.

    Args:
        ownership: the arbitration every drag phase goes through.
        scale: arrow length of each gizmo [m].
        n_axes: the task axes the hand moves in: 2 (the XY plane, at GIZMO_Z) or 3 (x, y and z).
    """

    def __init__(self, ownership: HandOwnership, *, scale: float = GIZMO_SCALE, n_axes: int = 2) -> None:
        self._ownership = ownership
        self._scale = scale
        self.n_axes = n_axes
        self._lock = threading.Lock()
        self._gizmos: dict[int, viser.TransformControlsHandle] = {}
        self.refusals = 0
        """Drags refused because someone else held the hand (for tests)."""

    def attach(self, client: viser.ClientHandle, position: tuple[float, ...]) -> None:
        """Give ``client`` its gizmo at the end-effector ``position`` (n_axes,) [m]."""
        n = self.n_axes
        gizmo = client.scene.add_transform_controls(
            GIZMO_NAME,
            scale=self._scale,
            active_axes=(True, True, n == 3),
            disable_rotations=True,
            depth_test=False,
            position=self._where(position),
        )
        client_id = client.client_id
        ownership = self._ownership

        # async: phases arrive in order on viser's event loop; nothing here blocks.
        @gizmo.on_update
        async def _(event: viser.TransformControlsEvent) -> None:
            point = tuple(float(v) for v in event.target.position[:n])
            if event.phase == "start":
                if ownership.grab(client_id) == "refused":
                    self.refusals += 1
                    if event.client is not None:
                        event.client.add_notification(
                            HAND_TAKEN_TITLE,
                            hand_taken_body(ownership.owner),
                            color="yellow",
                            auto_close_seconds=5.0,
                        )
            elif event.phase == "update":
                if all(math.isfinite(v) for v in point):  # a page could send anything
                    ownership.move(client_id, point)
            elif event.phase == "end":
                ownership.release(client_id)
            else:
                assert_never(event.phase)

        with self._lock:
            self._gizmos[client_id] = gizmo

    def detach(self, client_id: int) -> None:
        """The client left: release its hand and forget its gizmo."""
        self._ownership.forget(client_id)
        with self._lock:
            self._gizmos.pop(client_id, None)

    def follow(self, ee: np.ndarray) -> None:
        """Put every gizmo that is not being dragged on the end-effector.

        A gizmo under a drag is left alone: setting its position from the
        server would make it jump under the user's mouse (docs/viser-notes.md).
        """
        position = self._where(ee)
        with self._lock:
            items = list(self._gizmos.items())
        for client_id, gizmo in items:
            if self._ownership.is_dragging(client_id):
                continue
            if np.allclose(gizmo.position, position, atol=1e-4):
                continue
            gizmo.position = position

    def _where(self, point: np.ndarray | tuple[float, ...]) -> np.ndarray:
        """A gizmo's pose (3,) for an end-effector or hand ``point`` [m]: on the arm's plane for 2 axes."""
        if self.n_axes == 2:
            return np.array([point[0], point[1], GIZMO_Z])
        return np.array([point[0], point[1], point[2]], dtype=np.float64)
