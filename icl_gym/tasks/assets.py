"""MuJoCo XML variants with the forbidden region drawn in, written once to a cache folder.

The drawn geoms are visual only (``contype=0 conaffinity=0``, static): they change no physics, which a test
checks by comparing observations with the bare base env.
"""

from __future__ import annotations

import hashlib
import os
import tempfile
from pathlib import Path

import gymnasium.envs.mujoco as gym_mujoco

_UPSTREAM_ASSETS = Path(gym_mujoco.__file__).resolve().parent / "assets"
FORBIDDEN_RGBA = "0.9 0.15 0.1 0.35"


def cache_dir() -> Path:
    """``$ICL_GYM_CACHE`` or ``~/.cache/icl_gym``; falls back to the temp folder when home is read-only."""
    root = os.environ.get("ICL_GYM_CACHE")
    path = Path(root) if root else Path.home() / ".cache" / "icl_gym"
    try:
        (path / "assets").mkdir(parents=True, exist_ok=True)
    except OSError:
        path = Path(tempfile.gettempdir()) / "icl_gym"
        (path / "assets").mkdir(parents=True, exist_ok=True)
    return path / "assets"


def write_cached_xml(name: str, text: str) -> str:
    """Write ``text`` to a content-addressed file (atomically) and return its absolute path."""
    digest = hashlib.sha256(text.encode()).hexdigest()[:12]
    target = cache_dir() / f"{name}-{digest}.xml"
    if not target.exists():
        fd, tmp = tempfile.mkstemp(dir=target.parent, suffix=".tmp")
        with os.fdopen(fd, "w") as fh:
            fh.write(text)
        os.replace(tmp, target)
    return str(target)


def wall_geom(x: float, half_y: float, half_z: float, center_z: float) -> str:
    """A thin translucent slab at ``x``: the boundary of an x-position constraint."""
    return (
        f'<geom name="icl_forbidden_wall" type="box" pos="{x:.6g} 0 {center_z:.6g}" '
        f'size="0.01 {half_y:.6g} {half_z:.6g}" rgba="{FORBIDDEN_RGBA}" contype="0" conaffinity="0" mass="0"/>'
    )


def upstream_xml_with(xml_name: str, extra_geoms: str) -> str:
    """The upstream Gymnasium asset ``xml_name`` with ``extra_geoms`` added to its worldbody; returns a path."""
    text = (_UPSTREAM_ASSETS / xml_name).read_text()
    if "<worldbody>" not in text:
        raise RuntimeError(f"{xml_name}: expected a <worldbody> element in the upstream asset")
    text = text.replace("<worldbody>", "<worldbody>\n    " + extra_geoms, 1)
    return write_cached_xml(Path(xml_name).stem, text)
