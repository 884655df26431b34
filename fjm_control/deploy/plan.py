"""The node set of a run and every parameter set over its files: the one plan behind ``fjm run``
and the launch files.

:func:`node_sets` is the one function that decides a node's overrides: the scheme's wiring (the
mixer's inputs, whether ``pd_flc`` follows the shaped reference), the rate, the margins the plant
takes from the scheme's delay margin, the readers the plant waits for, the lock-step settings and
the recorder's facts about the run. ``fjm run`` renders them as ``-p name:=value`` arguments
(:func:`node_args`, :func:`composed_args`); a launch file passes the same values to ``Node``
(:func:`launches`).
"""

from __future__ import annotations

import dataclasses
import json
import pathlib

from fjm_control.core.defaults import RATE_HZ, REALTIME_LEAD_S, margin_settings
from fjm_control.core.graph import COMPOSABLE, EXECUTABLES
from fjm_control.deploy.spec import Resolved, RunSpec

LOCKSTEP_TIMEOUT_S = 60.0
"""plant_sim ``lockstep_timeout`` in a lock-step run: its 0 V on a late command would part the run
from the offline loop, and a loaded machine can delay a command by more than the default 1 s (a
node that dies ends the run anyway)."""
LOCKSTEP_STARTUP_S = 600.0
"""plant_sim ``startup_timeout`` in a lock-step run: its 0 V on sample 0 would shift the whole run
one period from the offline loop."""
LOCKSTEP_ACK_WAIT_S = 60.0
"""plant_sim ``exit_ack_timeout`` in a lock-step run: the plant waits only for the controllers, so
on a loaded machine this process and the recorder lag it by hundreds of samples when it ends (a
2 s wait left a run 900 samples short); the wait ends once they have acknowledged all."""


def margin_ms(spec: RunSpec) -> float:
    """The delay margin (ms) of ``spec``'s scheme at its rate: the scheme record's at the default
    rate, else computed by the offline loop (a few seconds)."""
    if spec.rate == RATE_HZ:
        return spec.record.delay_margin_ms
    from fjm_control.offline.delay_margin import delay_margin

    return delay_margin(spec.scheme, 1.0 / spec.rate).ms


def observers(spec: RunSpec, launcher_reads: bool) -> int:
    """Joint-state readers outside the scheme's nodes that the plant waits for: the launcher's own
    (``fjm run`` records the response; a launch file has none), the recorder's and the live
    view's (each would otherwise count in place of a controller not yet matched)."""
    return int(launcher_reads) + (spec.bag is not None) + (spec.live is not None)


def node_sets(node: str, r: Resolved, logdir: pathlib.Path | None, launcher_reads: bool = True) -> dict[str, object]:
    """The parameters set on ``node`` over its parameter files, as typed values. ``logdir`` (None:
    no statistics files) holds the plant's and the mixer's statistics. A margin that a parameter
    file sets on the plant stands."""
    spec, scheme = r.spec, r.spec.record
    sets: dict[str, object] = {}
    if node == "mixer":
        sets["inputs"] = list(scheme.controllers)
    if node == "pd_flc":
        sets["use_shaped_reference"] = scheme.shaped
    if spec.rate_hz is not None and (node == "plant_sim" or EXECUTABLES[node].reads_samples):
        sets["rate_hz"] = float(spec.rate_hz)
    if node == "plant_sim":
        sets["wait_for_subscribers"] = scheme.sample_readers + 1 + observers(spec, launcher_reads)
        if logdir is not None:
            sets["stats_file"] = str(logdir / "plant_stats.json")
        given = r.given(node)
        for name, value in margin_settings(margin_ms(spec), spec.rate).items():
            if name not in given:
                sets[name] = value
    if node == "fjm_live":
        sets |= {"port": spec.live, "delay_margin_ms": float(margin_ms(spec))}
        if spec.live_host is not None:
            sets["host"] = spec.live_host
        if logdir is not None:
            sets["stats_file"] = str(logdir / "live_stats.json")
    if node == "mixer" and logdir is not None:
        sets["stats_file"] = str(logdir / "mixer_stats.json")
    if node == "recorder":
        sets |= {"output": str(spec.bag), "storage": spec.storage, "control_duration": float(spec.duration),
                 "scheme": spec.scheme, "settings": json.dumps(settings(r), sort_keys=True)}
        if spec.recorder_niceness is not None:
            sets["niceness"] = spec.recorder_niceness
    if spec.lockstep:
        if node == "plant_sim":
            sets |= {"lockstep": True, "duration": float(spec.duration), "lockstep_timeout": LOCKSTEP_TIMEOUT_S,
                     "startup_timeout": LOCKSTEP_STARTUP_S, "exit_ack_timeout": LOCKSTEP_ACK_WAIT_S}
        else:
            sets["use_sim_time"] = True
        if node == "mixer":
            sets["policy"] = "all"
        if node == "pd_flc":
            sets["wait_for_shaped"] = True
        if node == "reference":
            sets["start_delay"] = 0.0
    elif node == "reference" and "start_delay" not in r.given(node):
        sets["start_delay"] = REALTIME_LEAD_S
    return sets | {name: value for n, name, value in spec.sets if n == node}


def settings(r: Resolved) -> dict[str, object]:
    """The run's settings the recorder writes into the bag (:data:`fjm_control.io.bag.SETTINGS_KEY`):
    the plant's rate and margins as it gets them (set over the files, else the files', else the
    derived ones)."""
    spec = r.spec
    given = r.given("plant_sim") | (node_sets("plant_sim", r, None) if "plant_sim" in spec.nodes else {})
    out: dict[str, object] = {"scheme": spec.scheme, "rate_hz": float(given.get("rate_hz", spec.rate)),
                              "lockstep": spec.lockstep,
                              "plant": spec.plant, "composed": spec.composed, "duration_s": spec.duration,
                              "delay_margin_ms": margin_ms(spec), "transport": spec.transport,
                              "params": [str(r.params), *map(str, spec.extra_params)]}
    out |= {k: given.get(k, v) for k, v in margin_settings(margin_ms(spec), spec.rate).items()}
    return out


def render(value: object) -> str:
    """A value as ``-p name:=value`` writes it (YAML; a string that YAML would read as something
    else is single-quoted)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(render(v) for v in value) + "]"
    text = str(value)
    if isinstance(value, str) and (not text or any(c in text for c in "{}[],:#'\"&*!|>%@`") or
                                   text.lower() in ("true", "false", "yes", "no", "on", "off", "null", "~")
                                   or _is_number(text)):
        return "'" + text.replace("'", "''") + "'"
    return text


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def node_args(node: str, r: Resolved, logdir: pathlib.Path | None, overrides: dict[str, object] | None = None
              ) -> list[str]:
    """Arguments of ``node``'s entry point; the recorder reads no ``extra_params``; ``overrides``
    replace or add to what :func:`node_sets` sets."""
    args = ["--ros-args", "--params-file", str(r.params)]
    for extra in r.spec.extra_params if node != "recorder" else ():
        args += ["--params-file", str(extra)]
    for k, v in (node_sets(node, r, logdir) | (overrides if overrides is not None else {})).items():
        args += ["-p", f"{k}:={render(v)}"]
    return args


def composed_args(r: Resolved, logdir: pathlib.Path | None, nodes: tuple[str, ...] | None = None) -> list[str]:
    """Arguments of the ``composed`` entry point: each node's settings prefixed with its name."""
    nodes = nodes if nodes is not None else tuple(n for n in r.spec.nodes if n in COMPOSABLE)
    args = ["--scheme", r.spec.scheme, "--nodes", ",".join(nodes), "--ros-args", "--params-file", str(r.params)]
    for extra in r.spec.extra_params:
        args += ["--params-file", str(extra)]
    for node in nodes:
        for k, v in node_sets(node, r, logdir).items():
            args += ["-p", f"{node}:{k}:={render(v)}"]
    return args


@dataclasses.dataclass(frozen=True)
class Launch:
    """One node of a launch file: its executable (and node name), parameter files, the values
    set over them, and the variables added to its environment."""

    name: str
    params: tuple[str, ...]
    sets: dict[str, object]
    env: dict[str, str]


def launches(r: Resolved, env: dict[str, dict[str, str]]) -> list[Launch]:
    """The nodes of a launch file for ``r`` (no launcher reader, no statistics files), each with
    ``env[name]``: what :func:`node_args` gives ``fjm run``'s processes, less what only ``fjm run``
    has (its own reader, its log directory)."""
    files = (str(r.params), *map(str, r.spec.extra_params))
    return [Launch(n, files if n != "recorder" else files[:1], node_sets(n, r, None, launcher_reads=False),
                   env.get(n, {})) for n in r.spec.nodes]


DRIVER_SETTINGS = ("rate_hz", "command_timeout", "max_command_age", "latency_warning")
"""The parameters of an external plant that ``fjm run`` reads and compares with its scheme's needs."""


def driver_disagreements(values: dict[str, float] | None, rate: float, margin: float) -> list[str]:
    """What an external plant's settings ``values`` (:data:`DRIVER_SETTINGS` it declares; None:
    unreadable) do not meet for a scheme at ``rate`` (Hz) with a delay margin ``margin`` (ms): its
    rate, an answer-age bound within the margin less one period (what ``fjm run`` sets on
    ``plant_sim``), a watchdog within the margin. Empty when they agree."""
    if values is None:
        return ["its parameters could not be read (no answer from its get_parameters service)"]
    need = margin_settings(margin, rate)["max_command_age"]
    out = []
    r = values.get("rate_hz")
    if r is None:
        out.append(f"rate_hz is not declared (the scheme runs at {rate:g} Hz)")
    elif abs(r - rate) > 1e-9 * rate:
        out.append(f"rate_hz is {r:g} Hz; the scheme runs at {rate:g} Hz")
    age = values.get("max_command_age")
    if age is None:
        out.append(f"max_command_age is not declared: answers later than the {margin:g} ms delay margin "
                   f"may be applied")
    elif not age > 0.0:
        out.append(f"max_command_age is 0 (off): answers later than the {margin:g} ms delay margin are applied")
    elif age > need * (1 + 1e-9):
        out.append(f"max_command_age is {age * 1e3:g} ms; the scheme needs at most {need * 1e3:g} ms "
                   f"(its {margin:g} ms delay margin less one period)")
    timeout = values.get("command_timeout")
    if timeout is None:
        out.append("command_timeout is not declared")
    elif timeout * 1e3 > margin:
        out.append(f"command_timeout is {timeout * 1e3:g} ms, beyond the {margin:g} ms delay margin: a lost "
                   f"command stream holds the last voltage longer than the controllers tolerate")
    return out
