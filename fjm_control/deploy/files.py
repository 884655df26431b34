"""Parameter files: where a scheme's file is, what a file sets, and names no node declares."""

from __future__ import annotations

import difflib
import importlib
import pathlib
import sys

from fjm_control.core.graph import EXECUTABLES

WILDCARD = "/**"
"""The section of a parameter file that applies to every node."""

BUILTIN = frozenset({"use_sim_time", "start_type_description_service"})
"""Parameters every rclpy node declares by itself."""


def config_file(name: str, suffix: str = ".yaml") -> pathlib.Path:
    """``config/<name><suffix>`` (an absolute ``name`` as it is): the source tree's ``config/``
    or the installed share dir; FileNotFoundError naming where it looked."""
    if pathlib.Path(name).is_absolute():
        path = pathlib.Path(name)
        if path.exists():
            return path
        raise FileNotFoundError(f"no file {path}")
    file = name if name.endswith(suffix) else f"{name}{suffix}"
    here = pathlib.Path(__file__).resolve().parents[2] / "config" / file
    if here.exists():
        return here
    shares = [pathlib.Path(sys.prefix) / "share" / "fjm_control"]
    try:
        from ament_index_python.packages import PackageNotFoundError, get_package_share_directory

        try:
            shares.insert(0, pathlib.Path(get_package_share_directory("fjm_control")))
        except PackageNotFoundError:
            pass
    except ImportError:
        pass
    for share in shares:
        path = share / "config" / file
        if path.exists():
            return path
    raise FileNotFoundError(f"no file {file} (looked at {here} and in {', '.join(str(s) for s in shares)})")


def read_params_file(path: pathlib.Path) -> dict:
    """A parameter file's YAML document; ValueError naming the file if it does not parse or is
    not a mapping."""
    import yaml

    try:
        doc = yaml.safe_load(pathlib.Path(path).read_text())
    except yaml.YAMLError as exc:
        raise ValueError(f"parameter file {path} is not valid YAML: {exc}") from None
    except OSError as exc:
        raise ValueError(f"parameter file {path} cannot be read: {exc.strerror}") from None
    doc = doc if doc is not None else {}
    if not isinstance(doc, dict):
        raise ValueError(f"parameter file {path} must map node names to ros__parameters")
    return doc


def flatten(params: dict, prefix: str = "") -> dict[str, object]:
    """Nested parameters as ROS names them: ``{a: {b: 1}}`` is ``a.b``."""
    out: dict[str, object] = {}
    for key, value in params.items():
        name = f"{prefix}{key}"
        if isinstance(value, dict):
            out |= flatten(value, name + ".")
        else:
            out[name] = value
    return out


def sections(doc: dict) -> dict[str, dict]:
    """Node (or :data:`WILDCARD`) -> its ``ros__parameters`` in a parameter file's document, by
    their full (dotted) names; a leading ``/`` of a node name dropped."""
    out: dict[str, dict] = {}
    for key, section in doc.items():
        params = section.get("ros__parameters") if isinstance(section, dict) else None
        if isinstance(params, dict):
            name = str(key) if key == WILDCARD else str(key).lstrip("/")
            out.setdefault(name, {}).update(flatten(params))
    return out


def given(node: str, docs: list[dict]) -> dict[str, object]:
    """What ``docs`` (parameter files, later ones win) set on ``node``: its own section and
    :data:`WILDCARD`'s."""
    out: dict[str, object] = {}
    for doc in docs:
        s = sections(doc)
        out |= s.get(WILDCARD, {}) | s.get(node, {})
    return out


def has_parameters(node: str) -> bool:
    """Whether ``node`` is an executable whose parameters are known (``composed`` holds other
    nodes'; a name that is no fjm executable: True, judged by name)."""
    exe = EXECUTABLES.get(node)
    return exe is None or hasattr(importlib.import_module(exe.module), "parameter_names")


def declared(node: str, overrides: dict[str, object] | None = None) -> frozenset[str]:
    """Every parameter executable ``node`` declares (its module's ``parameter_names``) and the
    ones rclpy declares itself; ``overrides`` may choose a variant (``fjm_driver``'s device)."""
    module = importlib.import_module(EXECUTABLES[node].module)
    return frozenset(module.parameter_names(overrides)) | BUILTIN


def unknown(name: str, known: frozenset[str]) -> bool:
    """``name`` is none of ``known`` (a known ``prefix.*`` admits every ``prefix.`` name)."""
    if name in known or name.startswith("qos_overrides."):
        return False
    return not any(k.endswith(".*") and name.startswith(k[:-1]) for k in known)


def nearest(name: str, known: frozenset[str]) -> str:
    close = difflib.get_close_matches(name, sorted(known), n=3, cutoff=0.5)
    return f"nearest: {', '.join(close)}" if close else f"declared: {', '.join(sorted(known - BUILTIN))}"
