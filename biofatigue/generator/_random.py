"""Named, independent random streams: one per (seed, subject, visit, purpose).

Streams are keyed by names rather than drawn in sequence, so the same subject gets the same
numbers whichever other subjects are generated, and a motion can be regenerated on its own
(e.g. subject A's gait with subject B's fatigue profile).
"""

from __future__ import annotations

import zlib

import numpy as np


def rng_for(seed: int, *keys: str) -> np.random.Generator:
    """A generator determined by ``seed`` and the ``keys`` (names, in order) only."""
    words = [int(seed)] + [zlib.crc32(str(k).encode("utf-8")) for k in keys]
    return np.random.default_rng(np.random.SeedSequence(words))
