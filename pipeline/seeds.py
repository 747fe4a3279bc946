"""Seeds derived from the root seed and an object id, so that results do not depend on worker
count, order, retries or resumes."""

from __future__ import annotations

import hashlib

import numpy as np


def derive_seed(root_seed: int, *keys: str | int) -> int:
    """A 63-bit seed from the root seed and any keys (object id, stage name, ...).

    SHA-256 of the keys' text: stable across processes, machines and Python versions (unlike
    ``hash()``, which is salted per process).
    """
    text = "\x1f".join(str(k) for k in (root_seed, *keys))
    return int.from_bytes(hashlib.sha256(text.encode()).digest()[:8], "little") >> 1


def rng_for(root_seed: int, *keys: str | int) -> np.random.Generator:
    """A numpy Generator seeded by :func:`derive_seed`."""
    return np.random.default_rng(derive_seed(root_seed, *keys))
