"""Checks that the installed versions are the ones acbins was built for (`make setup` runs it).

pip can silently backtrack (e.g. to pyrender 0.1.18 when PyOpenGL>=3.1.7 is asked next to it,
see REFERENCES.md); this turns such a resolution into a loud failure.
"""

from __future__ import annotations

import sys
from importlib.metadata import PackageNotFoundError, version


def _release(v: str) -> tuple[int, ...]:
    """'2.13.0+cpu' -> (2, 13, 0)."""
    return tuple(int(p) for p in v.split("+")[0].split(".") if p.isdigit())


# distribution -> (predicate on the version string, what we expect)
EXPECTED: dict[str, tuple] = {
    "pyrender": (lambda v: v == "0.1.45", "== 0.1.45"),
    "PyOpenGL": (lambda v: v == "3.1.7", "== 3.1.7 (installed after pyrender; OSMesa)"),
    "zarr": (lambda v: v.startswith("3."), "3.x"),
    "torch": (lambda v: _release(v)[:2] >= (2, 4), ">= 2.4"),
    "trimesh": (lambda v: int(v.split(".")[0]) >= 4, ">= 4"),
    "embreex": (lambda v: True, "installed"),
    "python-fcl": (lambda v: True, "installed"),
    "fpsample": (lambda v: True, "installed"),
    "mujoco": (lambda v: _release(v)[:1] == (4,), "4.x (acbins.sim uses its 4.x spec API)"),
    "coacd": (lambda v: True, "installed"),
}


def problems() -> list[str]:
    """Installed distributions that are missing or not at the expected version."""
    out = []
    for dist, (ok, want) in EXPECTED.items():
        try:
            have = version(dist)
        except PackageNotFoundError:
            out.append(f"{dist}: not installed (want {want})")
            continue
        if not ok(have):
            out.append(f"{dist}: {have} installed, want {want}")
    return out


def main() -> int:
    found = problems()
    for line in found:
        print(f"check-install: {line}", file=sys.stderr)
    if not found:
        print("check-install: dependency versions ok")
    return 1 if found else 0


if __name__ == "__main__":
    raise SystemExit(main())
