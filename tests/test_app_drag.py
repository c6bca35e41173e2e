"""Drag ownership of the hand (app._drag), without a server.

The stand-in for the loop records every ``set_hand`` call, so each test can
check exactly what the loop would have been told.
"""

from __future__ import annotations

import math
import threading

import pytest

from app._drag import HandOwnership, Workspace

A, B = 1, 2  # two client ids


class Recorder:
    """Stands in for ``RealtimeLoop.set_hand``."""

    def __init__(self) -> None:
        self.calls: list[tuple[float, float] | None] = []

    def __call__(self, point: tuple[float, float] | None) -> None:
        self.calls.append(point)

    @property
    def last(self) -> tuple[float, float] | str | None:
        return self.calls[-1] if self.calls else "never called"


@pytest.fixture
def hand() -> Recorder:
    return Recorder()


@pytest.fixture
def ownership(hand: Recorder) -> HandOwnership:
    return HandOwnership(hand, Workspace(r_min=0.05, r_max=1.65))


def test_first_grabber_owns_and_moves_the_hand(ownership: HandOwnership, hand: Recorder) -> None:
    assert ownership.grab(A) == "granted"
    assert ownership.move(A, (0.3, 0.4))
    assert ownership.owner == A
    assert hand.last == (0.3, 0.4)


def test_second_grabber_is_refused_and_ignored(ownership: HandOwnership, hand: Recorder) -> None:
    ownership.grab(A)
    ownership.move(A, (0.3, 0.4))
    assert ownership.grab(B) == "refused"
    assert not ownership.move(B, (-0.5, 0.5))
    assert not ownership.release(B)
    assert hand.calls == [(0.3, 0.4)]
    assert ownership.owner == A


def test_release_sends_none_and_frees_the_hand(ownership: HandOwnership, hand: Recorder) -> None:
    ownership.grab(A)
    ownership.move(A, (0.3, 0.4))
    assert ownership.release(A)
    assert hand.last is None
    assert ownership.owner is None
    assert ownership.grab(B) == "granted"


def test_disconnect_of_owner_sends_none(ownership: HandOwnership, hand: Recorder) -> None:
    ownership.grab(A)
    ownership.move(A, (0.3, 0.4))
    assert ownership.forget(A)
    assert hand.last is None
    assert ownership.owner is None
    assert not ownership.is_dragging(A)
    # The synthetic "end" viser sends after a disconnect must be harmless.
    assert not ownership.release(A)
    assert hand.calls == [(0.3, 0.4), None]


def test_disconnect_of_non_owner_changes_nothing(ownership: HandOwnership, hand: Recorder) -> None:
    ownership.grab(A)
    ownership.move(A, (0.3, 0.4))
    ownership.grab(B)
    assert not ownership.forget(B)
    assert ownership.owner == A
    assert hand.calls == [(0.3, 0.4)]


def test_refused_gesture_does_not_take_over_when_owner_lets_go(ownership: HandOwnership, hand: Recorder) -> None:
    ownership.grab(A)
    ownership.grab(B)
    ownership.release(A)
    # B's gesture started while A held the hand: still ignored, no jump of force.
    assert not ownership.move(B, (0.9, 0.0))
    assert hand.last is None
    ownership.release(B)
    assert ownership.grab(B) == "granted"
    assert ownership.move(B, (0.9, 0.0))


def test_update_without_start_counts_as_a_grab(ownership: HandOwnership, hand: Recorder) -> None:
    assert ownership.move(A, (0.2, 0.3))  # a lost "start" must not leave a drag with no force
    assert ownership.owner == A


def test_is_dragging_tracks_every_gesture(ownership: HandOwnership) -> None:
    ownership.grab(A)
    ownership.grab(B)
    assert ownership.is_dragging(A) and ownership.is_dragging(B)
    ownership.release(B)
    assert not ownership.is_dragging(B) and ownership.is_dragging(A)


@pytest.mark.parametrize(
    ("point", "expected"),
    [
        ((0.3, 0.4), (0.3, 0.4)),  # inside: unchanged
        ((3.0, 4.0), (0.99, 1.32)),  # r = 5 -> r_max = 1.65 along the same ray
        ((0.0, 0.01), (0.0, 0.05)),  # too close to the singular base -> r_min
        ((0.0, 0.0), (0.05, 0.0)),  # the base itself: a fixed direction
    ],
)
def test_workspace_clamps_radially(point: tuple[float, float], expected: tuple[float, float]) -> None:
    clamped = Workspace(r_min=0.05, r_max=1.65).clamp(point)
    assert clamped == pytest.approx(expected, abs=1e-12)


def test_moves_are_clamped_before_the_loop_sees_them(ownership: HandOwnership, hand: Recorder) -> None:
    ownership.grab(A)
    ownership.move(A, (30.0, 0.0))
    assert hand.last == pytest.approx((1.65, 0.0))


def test_non_finite_point_is_refused(ownership: HandOwnership, hand: Recorder) -> None:
    ownership.grab(A)
    with pytest.raises(ValueError, match="hand point must be finite"):
        ownership.move(A, (math.nan, 0.0))
    assert hand.calls == []


def _race_release_against_moves() -> tuple[HandOwnership, Recorder]:
    rec = Recorder()
    own = HandOwnership(rec)
    own.grab(A)
    go = threading.Event()

    def mover() -> None:
        go.wait()
        for k in range(200):
            own.move(A, (0.3 + 1e-4 * k, 0.3))

    thread = threading.Thread(target=mover)
    thread.start()
    go.set()
    own.release(A)
    thread.join()
    return own, rec


@pytest.mark.parametrize("attempt", range(50))
def test_release_is_never_overtaken_by_a_concurrent_move(attempt: int) -> None:
    """Moves and a release race from two threads; what the loop heard last must match the owner.

    After the release the mover may take the hand again (its moves count as a
    grab), but a move must never land between the release decision and its
    ``set_hand(None)``.
    """
    own, rec = _race_release_against_moves()
    if own.owner is None:
        assert rec.last is None
    else:
        assert rec.last is not None and rec.last != "never called"
