"""The node graph as data: every executable of the package.

The one table behind the console scripts (``setup.py``, :mod:`fjm_control.ros.entry`),
``fjm run``, the ``composed`` process and the launch files; the nodes of each scheme are its
record's (:mod:`fjm_control.core.schemes`). Standard library only:
``setup.py`` reads this file before the package is installed (so no
``from __future__ import annotations``: dataclasses then need the module in ``sys.modules``).
"""

from dataclasses import dataclass


@dataclass(frozen=True)
class Executable:
    """One ``ros2 run fjm_control <name>`` executable.

    ``module`` holds its ``main()``; ``node_class`` names the Node subclass that
    ``composed`` can build in its own process (None: not composable);
    ``reads_samples``: it answers every plant sample; ``rt_priority``: its
    SCHED_FIFO priority with ``fjm run --realtime`` (0: none, and its memory unlocked: it is no
    part of the loop); ``stops_last``: when its launcher dies
    (:mod:`fjm_control.ros.lifeline`) it stops only once its sources are quiet: the plant or a
    driver after its command sources, leaving the watchdog's 0 V applied, the recorder after every
    stream it records, as ``fjm run`` orders a stop.
    """

    module: str
    node_class: str | None = None
    reads_samples: bool = False
    rt_priority: int = 50
    stops_last: bool = False


EXECUTABLES: dict[str, Executable] = {
    "plant_sim": Executable("fjm_plant_sim.nodes.plant_sim", "PlantSimNode", rt_priority=60, stops_last=True),
    "fjm_driver": Executable("fjm_plant_sim.nodes.driver", rt_priority=60, stops_last=True),
    "reference": Executable("fjm_control.nodes.reference", "ReferenceNode"),
    "zvdd_shaper": Executable("fjm_control.nodes.zvdd_shaper", "ShaperNode", reads_samples=True),
    "pd_flc": Executable("fjm_control.nodes.pd_flc", "PDFLCNode", reads_samples=True),
    "nc_flc": Executable("fjm_control.nodes.nc_flc", "NCFLCNode", reads_samples=True),
    "mixer": Executable("fjm_control.nodes.mixer", "MixerNode"),
    "recorder": Executable("fjm_control.nodes.recorder", rt_priority=40, stops_last=True),
    "composed": Executable("fjm_control.nodes.composed", rt_priority=60),
    "fjm_live": Executable("fjm_control.nodes.live", rt_priority=0),
}
"""Every node executable. The sample clock runs above the controllers, the recorder below them
(it must keep up, not preempt the loop), the live view at normal priority (it takes what the loop
leaves)."""

SAMPLE_READERS = tuple(name for name, e in EXECUTABLES.items() if e.reads_samples)
"""Nodes that read every plant sample; with the reference node and the recorder, the plant
waits for all of them before its first sample."""

COMPOSABLE = {name: e for name, e in EXECUTABLES.items() if e.node_class is not None}
"""The executables whose node ``composed`` can build."""

