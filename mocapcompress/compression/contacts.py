"""Stage: keys so that playback does not slide a planted foot (``contacts=true``).

Contacts are detected once on the original (:mod:`mocapcompress.contacts`, through
the :class:`~mocapcompress.metrics.Reference`). :func:`enforce_contacts` adds keys,
round by round, at the frame where the reconstructed foot strays farthest
(horizontally) from the original inside every interval whose extra slide exceeds the
tolerance (once every frame is within half the tolerance, no drift can exceed it); all
intervals are handled in one vectorised pass per round.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from mocapcompress.compression.refine import hold_tolerance
from mocapcompress.compression.stage import Builder, Work
from mocapcompress.contacts import drift, foot_slide
from mocapcompress.metrics import Reference, reconstruction_positions

__all__ = ["hold_contacts", "enforce_contacts"]


def hold_contacts(work: Work, keys: NDArray[np.int64]) -> NDArray[np.int64]:
    """Stage: with ``contacts=true``, :func:`enforce_contacts`, then the tolerance held again.

    Runs after the tolerance stage so the contact keys are added to the set that is kept;
    new keys move fitted values too, so the bound is re-held after them.
    """
    if not work.settings.contacts:
        return keys
    slide = work.settings.slide_tolerance.scene_units(work.reference)
    keys = enforce_contacts(work.reference, keys, work.build, slide)
    bound = work.bound
    return keys if bound is None else hold_tolerance(work.reference, keys, work.build, bound)


def enforce_contacts(
    reference: Reference,
    keys: NDArray[np.int64],
    build: Builder,
    tolerance: float,
    max_rounds: int = 30,
) -> NDArray[np.int64]:
    """``keys`` plus the keys needed so no contact interval slides more than ``tolerance`` (scene units).

    Parameters
    ----------
    reference : Reference
        The original, its world positions and its contacts.
    keys : ndarray of int, shape (K,)
    build : callable
        ``build(clip, keys) -> KeyframedClip``, how key values are made.
    tolerance : float
        Largest extra slide allowed per interval, scene units.
    max_rounds : int
        Safety stop; each round adds at most one key per failing interval.
    """
    clip, truth, contacts = reference.clip, reference.positions, reference.contacts
    keys = np.asarray(keys, np.int64)
    if contacts.count == 0:
        return keys
    for _ in range(max_rounds):
        recon = reconstruction_positions(build(clip, keys))
        slide = foot_slide(contacts, truth, recon)
        bad = np.flatnonzero(slide > tolerance)
        if bad.size == 0:
            break
        # Worst frame of each failing interval: where the foot is farthest (horizontally) from the
        # original. Once every contact frame is within tolerance / 2, no drift can exceed it.
        _, ids, frames = drift(recon, contacts)
        off = recon[frames, contacts.joint[ids]] - truth[frames, contacts.joint[ids]]
        off[:, contacts.up] = 0.0
        dev = np.where(np.isin(ids, bad) & ~np.isin(frames, keys), np.linalg.norm(off, axis=-1), -1.0)
        order = np.lexsort((-dev, ids))
        first = np.r_[True, ids[order][1:] != ids[order][:-1]]
        pick = order[first]
        new = frames[pick][dev[pick] >= 0]
        if new.size == 0:
            break
        keys = np.union1d(keys, new)
    return keys
