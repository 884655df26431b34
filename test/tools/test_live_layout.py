"""``fjm live-layout``: the committed layout is the generated one, and every series it plots is a
channel the live view serves."""

from __future__ import annotations

import json

from fjm_control.core.live import DERIVED, FORWARDED, PLOTS
from fjm_control.tools.live_layout import LAYOUT, layout_json, main


def _panels(node: dict) -> list[dict]:
    if node.get("type") == "panel":
        return [node]
    return [p for item in node.get("items", []) for p in _panels(item["content"])]


def test_the_committed_layout_is_the_generated_one(tmp_path):
    assert main(["--check"]) == 0
    stale = tmp_path / "layout.json"
    stale.write_text("{}\n")
    assert main(["--check", "--out", str(stale)]) == 1
    assert main(["--out", str(stale)]) == 0 and stale.read_text() == LAYOUT.read_text()


def test_every_plotted_series_is_served_and_the_panels_are_there():
    panels = _panels(json.loads(layout_json())["content"])
    plots = [p for p in panels if p["panelType"] == "Plot"]
    assert [p["title"] for p in plots] == [title for title, _, _ in PLOTS]
    for p in plots:
        for series in p["config"]["paths"]:
            topic, _, field = series["value"].partition(".")
            if topic in DERIVED:
                assert field in DERIVED[topic]["properties"], series
            else:
                assert topic in FORWARDED and field.split("[")[0] in ("position", "velocity", "effort"), series
    kinds = [p["panelType"] for p in panels]
    assert "Parameters" in kinds
    (call,) = [p for p in panels if p["panelType"] == "ServiceCall"]
    assert call["config"]["serviceName"] == "/fjm/reset"
