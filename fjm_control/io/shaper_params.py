"""A ROS 2 parameter file for ``zvdd_shaper`` (shaper, wn, zeta), written atomically."""

from __future__ import annotations

import os
import re
import tempfile
from pathlib import Path

import numpy as np

from fjm_control.core.shapers import ShaperConfig
from fjm_control.core.shapers import design

_NODE_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")


def _yaml_float(name: str, v: float) -> str:
    s = np.format_float_positional(v, trim="0")
    if float(s) != v:
        raise ValueError(f"{name} = {v!r} does not round-trip through its decimal form")
    return s


def shaper_params_yaml(name: str, wn: float, zeta: float, *, node: str = "zvdd_shaper",
                       comment: str | None = None) -> str:
    """ROS 2 parameter file text for ``zvdd_shaper``: ``shaper``, ``wn`` (rad/s), ``zeta``.

    Values are checked against the node's declared ranges (``shapers.ShaperConfig``, the
    node's parameters: wn in [1e-3, 1e4] rad/s, zeta in [0, 0.99], and ``shapers.design``);
    ValueError otherwise. Floats are written in
    positional notation (``0.00001``, never ``1e-05``, which YAML 1.1 reads as a string)
    and always with a decimal point, so ROS declares them as doubles.
    """
    if wn is None or zeta is None:
        raise ValueError(f"wn and zeta must be numbers, got wn={wn!r}, zeta={zeta!r}")
    if not isinstance(node, str) or not _NODE_NAME.match(node):
        raise ValueError(f"node must be a ROS node name ([A-Za-z_][A-Za-z0-9_]*), got {node!r}")
    ShaperConfig(name, wn, zeta)
    w, z = float(wn), float(zeta)
    design(name, w, z)
    lines = []
    if comment:
        lines += [f"# {line}" for line in str(comment).splitlines()]
    lines += [f"{node}:", "  ros__parameters:", f"    shaper: {name}",
              f"    wn: {_yaml_float('wn', w)}", f"    zeta: {_yaml_float('zeta', z)}"]
    return "\n".join(lines) + "\n"


def write_params(path: str | os.PathLike[str], name: str, wn: float, zeta: float, *,
                 node: str = "zvdd_shaper", comment: str | None = None) -> Path:
    """Write :func:`shaper_params_yaml` to ``path`` atomically (temp file + rename).

    Values are validated before anything is written; on any failure an existing file at
    ``path`` is left untouched and no temporary file remains.
    """
    text = shaper_params_yaml(name, wn, zeta, node=node, comment=comment)
    dest = Path(path)
    fd, tmp = tempfile.mkstemp(dir=dest.parent, prefix=f".{dest.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            fh.write(text)
            fh.flush()
            os.fsync(fh.fileno())
        os.chmod(tmp, 0o644)
        os.replace(tmp, dest)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise
    return dest
