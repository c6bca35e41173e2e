"""Who holds the hand: drag ownership of the end-effector gizmo.

This module is pure logic (no viser). The gizmo wiring in ``_gizmo.py`` feeds
it the drag phases each client produces, and it decides what the loop hears
through ``set_hand``:

- the first client to grab the gizmo owns the hand until it lets go or
  disconnects; while it drags, its (clamped) gizmo position *is* the hand;
- a grab by anybody else is refused, the refused client's moves are ignored,
  and the caller is told so it can explain why;
- release or disconnect of the owner sends ``set_hand(None)`` at once, which
  makes the loop's spring force zero.

All methods are thread-safe: viser may call them from its event loop while
the display thread asks ``is_dragging``.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from typing import Literal

from smrac.hand import HandWorkspace

Point = tuple[float, ...]
"""A world point in the arm's base frame [m]: (x, y) for a planar arm, (x, y, z) for a spatial one."""

GrabResult = Literal["granted", "already_owner", "refused"]


Workspace = HandWorkspace
"""The annulus (a spherical shell for a 3-D point) the hand point is clamped to
(:class:`smrac.hand.HandWorkspace`, shared with the replay).

Clamping happens here, on the server: viser's ``translation_limits`` are
relative to the first pose drawn, not world coordinates (docs/viser-notes.md).
"""


class HandOwnership:
    """First-grabber-owns arbitration of the hand between clients.

    Args:
        set_hand: the loop's command, ``RealtimeLoop.set_hand``; receives a
            clamped point while the owner drags and ``None`` on release.
        workspace: where hand points are clamped to.
    """

    def __init__(
        self,
        set_hand: Callable[[Point | None], None],
        workspace: Workspace | None = None,
    ) -> None:
        self._set_hand = set_hand
        self._workspace = workspace if workspace is not None else Workspace()
        self._lock = threading.Lock()
        self._owner: int | None = None
        # Clients with a drag gesture in progress, owner or not. The display
        # thread must not move such a client's gizmo under its mouse.
        self._dragging: set[int] = set()
        # Clients whose current gesture was refused: ignored until they let
        # go, even if the owner releases meanwhile (no surprise takeover).
        self._refused: set[int] = set()

    @property
    def owner(self) -> int | None:
        """Client id that holds the hand, or ``None``."""
        return self._owner

    def is_dragging(self, client_id: int) -> bool:
        """Whether ``client_id`` has a drag gesture in progress."""
        with self._lock:
            return client_id in self._dragging

    def grab(self, client_id: int) -> GrabResult:
        """A drag started. Grants the hand if nobody holds it."""
        with self._lock:
            self._dragging.add(client_id)
            if self._owner is None:
                self._owner = client_id
                return "granted"
            if self._owner == client_id:
                return "already_owner"
            self._refused.add(client_id)
            return "refused"

    def move(self, client_id: int, point: Point) -> bool:
        """The gizmo of ``client_id`` moved to ``point``.

        An update that arrives while nobody owns the hand counts as a grab
        (a lost ``start`` must not leave a drag without force), unless this
        gesture was refused. Returns whether the point reached the loop.
        """
        clamped = self._workspace.clamp(point)
        with self._lock:
            self._dragging.add(client_id)
            if client_id in self._refused:
                return False
            if self._owner is None:
                self._owner = client_id
            if self._owner != client_id:
                return False
            # Inside the lock: a concurrent release must not be overtaken by
            # a stale move that re-applies the hand after set_hand(None).
            self._set_hand(clamped)
            return True

    def release(self, client_id: int) -> bool:
        """A drag ended. Returns whether this released the hand."""
        with self._lock:
            self._dragging.discard(client_id)
            self._refused.discard(client_id)
            if self._owner != client_id:
                return False
            self._owner = None
            self._set_hand(None)
            return True

    def forget(self, client_id: int) -> bool:
        """The client disconnected: same as a release, and idempotent."""
        return self.release(client_id)
