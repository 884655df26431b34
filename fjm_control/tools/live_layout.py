"""``fjm live-layout``: write (or ``--check``) the Foxglove layout of the live view,
config/fjm_live_layout.json, from :data:`fjm_control.core.live.PLOTS` (built with foxglove-sdk's
layout model): the plots, the Parameters panel and a Service Call panel for ``/fjm/reset``."""

from __future__ import annotations

import argparse
import json
import pathlib
import sys

from fjm_control.core.live import PLOTS

LAYOUT = pathlib.Path(__file__).resolve().parents[2] / "config" / "fjm_live_layout.json"


def layout_json() -> str:
    """The layout as the file holds it (indented JSON, a newline at the end)."""
    import foxglove.layouts as fl

    def plot(title: str, unit: str, series: tuple[tuple[str, str], ...]):
        return fl.PlotPanel(title=title, config=fl.PlotConfig(
            paths=[fl.PlotSeries(value=path, label=label, timestamp_method="receiveTime") for path, label in series],
            y_axis_label=unit, show_legend=True, legend_display="top", is_synced=True))

    plots = [fl.SplitItem(content=plot(*p)) for p in PLOTS]
    side = fl.SplitContainer(direction="column", items=[
        fl.SplitItem(proportion=3, content=fl.ParametersPanel(title="Controller parameters (live)")),
        fl.SplitItem(proportion=1, content=fl.ServiceCallPanel(title="Hub latch", config=fl.ServiceCallConfig(
            service_name="/fjm/reset", request_payload="{}", button_text="Reset the hub latch",
            button_tooltip="calls /fjm/reset (std_srvs/Trigger) on the plant or driver"))),
    ])
    layout = fl.Layout(content=fl.SplitContainer(direction="row", items=[
        fl.SplitItem(proportion=3, content=fl.SplitContainer(direction="column", items=plots)),
        fl.SplitItem(proportion=1, content=side),
    ]))
    return json.dumps(json.loads(layout.to_json()), indent=2) + "\n"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="fjm live-layout", description=__doc__.split("\n\n")[0])
    ap.add_argument("--check", action="store_true", help="exit 1 if the file differs from what it would be")
    ap.add_argument("--out", type=pathlib.Path, default=LAYOUT, help=f"where to write (default {LAYOUT})")
    a = ap.parse_args(argv)
    text = layout_json()
    if a.check:
        current = a.out.read_text() if a.out.exists() else ""
        if current != text:
            print(f"fjm live-layout: {a.out} is out of date; run fjm live-layout", file=sys.stderr)
            return 1
        return 0
    a.out.write_text(text)
    print(f"fjm live-layout: wrote {a.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
