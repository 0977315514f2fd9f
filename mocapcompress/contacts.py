"""Foot contacts: when a foot is planted, and how far a reconstruction slides it.

Detection, on the original's world positions:

- foot joints are those whose name contains ``foot``, ``toe``, ``ankle`` or
  ``heel`` (case-insensitive; end sites below them included);
- the up axis is the one along which the first pose is tallest (Y for BVH);
- a joint is in contact at a frame when it is within ``height`` (fraction of
  body height) of its own lowest level over the clip (its 2nd percentile, so
  a few noisy frames do not set the floor) **and** its horizontal speed is
  below ``speed`` body heights per second;
- contact intervals are maximal runs of such frames lasting at least
  ``min_duration`` seconds.

Foot slide of a reconstruction over an interval is how far the foot drifts
horizontally from where it was at the interval's first frame (the largest
such distance over the interval), minus the same drift of the original (a
real foot rolls a little): the extra slide that compression adds.

The compression stage that adds keys so planted feet hold is
:mod:`mocapcompress.compression.contacts`.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from mocapcompress import kinematics
from mocapcompress.model import Clip

__all__ = ["Contacts", "foot_joints", "detect_contacts", "foot_slide", "drift"]

_FOOT = re.compile(r"foot|toe|ankle|heel", re.IGNORECASE)


@dataclass(frozen=True)
class Contacts:
    """Contact intervals of one clip.

    Attributes
    ----------
    joint : ndarray of int, shape (N,)
        The foot joint of each interval.
    start, end : ndarray of int, shape (N,)
        First and last frame of each interval (inclusive).
    up : int
        Up axis (0, 1, 2).
    """

    joint: NDArray[np.int64]
    start: NDArray[np.int64]
    end: NDArray[np.int64]
    up: int

    @property
    def count(self) -> int:
        return int(self.joint.size)


def foot_joints(clip: Clip) -> NDArray[np.int64]:
    """Indices of the joints whose name says foot, toe, ankle or heel."""
    return np.array([j for j, n in enumerate(clip.skeleton.names) if _FOOT.search(n)], np.int64)


def _runs(mask: NDArray[np.bool_], min_len: int) -> tuple[NDArray[np.int64], NDArray[np.int64], NDArray[np.int64]]:
    """Runs of True along axis 0 of ``mask`` ``(F, n)``: column, first and last frame, length >= ``min_len``."""
    F, n = mask.shape
    padded = np.zeros((n, F + 2), np.int8)
    padded[:, 1:-1] = mask.T
    d = np.diff(padded, axis=1)
    sc, s = np.nonzero(d == 1)
    ec, e = np.nonzero(d == -1)  # both in row-major order, so they pair up
    keep = (e - s) >= min_len
    return sc[keep].astype(np.int64), s[keep].astype(np.int64), (e[keep] - 1).astype(np.int64)


def detect_contacts(
    clip: Clip,
    positions: NDArray[np.float64] | None = None,
    height: float = 0.03,
    speed: float = 0.3,
    min_duration: float = 0.1,
) -> Contacts:
    """Ground-contact intervals of the feet; see the module notes.

    Parameters
    ----------
    clip : Clip
    positions : ndarray, shape (F, J, 3), optional
        World positions of ``clip``, if already computed.
    height : float
        Contact band above each joint's floor, as a fraction of body height.
    speed : float
        Largest horizontal speed of a planted joint, body heights per second.
    min_duration : float
        Shortest contact, seconds.
    """
    truth = kinematics.world_positions(clip) if positions is None else positions
    up = int(np.argmax(np.ptp(truth[0], axis=0)))
    feet = foot_joints(clip)
    empty = np.zeros(0, np.int64)
    if feet.size == 0 or clip.num_frames < 3:
        return Contacts(empty, empty, empty, up)
    bh = kinematics.body_height(clip, truth)
    p = truth[:, feet]  # (F, n, 3)
    h = p[..., up]
    floor = np.percentile(h, 2.0, axis=0)
    horiz = np.delete(p, up, axis=-1)
    v = np.zeros(h.shape)
    v[1:-1] = np.linalg.norm(horiz[2:] - horiz[:-2], axis=-1) * (0.5 * clip.fps)  # central differences
    v[0], v[-1] = v[1], v[-2]
    mask = (h - floor < height * bh) & (v < speed * bh)
    col, s, e = _runs(mask, max(2, int(round(min_duration * clip.fps))))
    return Contacts(feet[col], s, e, up)


def drift(positions: NDArray[np.float64], contacts: Contacts) -> tuple[NDArray[np.float64], NDArray[np.int64],
                                                                      NDArray[np.int64]]:
    """Horizontal distance of the foot from where it was at its interval's first frame.

    Parameters
    ----------
    positions : ndarray, shape (F, J, 3)
        World positions of some playback of the clip.
    contacts : Contacts

    Returns
    -------
    distance : ndarray, shape (M,)
        One value per frame of every interval, intervals in order.
    ids : ndarray of int, shape (M,)
        The interval of each value.
    frames : ndarray of int, shape (M,)
        Its frame.
    """
    c = contacts
    lengths = c.end - c.start + 1
    ids = np.repeat(np.arange(c.count), lengths)
    frames = c.start[ids] + (np.arange(ids.size) - np.repeat(np.cumsum(lengths) - lengths, lengths))
    j = c.joint[ids]
    d = positions[frames, j] - positions[c.start[ids], j]
    d[:, c.up] = 0.0
    return np.linalg.norm(d, axis=-1), ids, frames


def foot_slide(contacts: Contacts, truth: NDArray[np.float64], recon: NDArray[np.float64]) -> NDArray[np.float64]:
    """Extra horizontal slide of each contact interval in a playback, scene units, shape (N,).

    Parameters
    ----------
    contacts : Contacts
        Detected on the original.
    truth, recon : ndarray, shape (F, J, 3)
        World positions of the original and of the playback.
    """
    if contacts.count == 0:
        return np.zeros(0)
    dr, ids, _ = drift(recon, contacts)
    do, _, _ = drift(truth, contacts)
    out = np.zeros(contacts.count)
    np.maximum.at(out, ids, dr - do)
    return out
