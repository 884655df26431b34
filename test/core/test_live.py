"""The live view's content (:mod:`fjm_control.core.live`): derived messages, names, values, address."""

from __future__ import annotations

import json
import math

import pytest

from fjm_control.core.live import (
    ANGLES, DERIVED, FORWARDED, LATENCY, LatencyPairs, LiveConfig, angles, check_host, coerce, is_loopback,
    parameter_name, split_parameter_name,
)
from fjm_control.core.topics import TOPIC_TYPES


def test_every_graph_topic_is_forwarded_and_no_derived_channel_takes_a_graph_name():
    assert FORWARDED == TOPIC_TYPES
    assert not set(DERIVED) & set(FORWARDED)
    for topic, schema in DERIVED.items():
        assert topic.startswith("/fjm/live/")
        assert schema["type"] == "object" and schema["properties"]
        json.dumps(schema)


def test_angles_are_degrees_with_the_tip_the_sum_of_hub_and_deflection():
    a = angles(math.radians(30.0), math.radians(-4.0), math.radians(50.0))
    assert a == pytest.approx({"hub_deg": 30.0, "deflection_deg": -4.0, "tip_deg": 26.0, "reference_deg": 50.0},
                              rel=1e-12)
    assert set(a) == set(DERIVED[ANGLES]["properties"])
    assert "reference_deg" not in angles(0.1, 0.0, None)


def test_latency_is_the_commands_publication_after_its_samples_beside_the_margin():
    pairs = LatencyPairs(5.0, keep=3)
    pairs.sample(1_000_000, 10_000_000)
    m = pairs.answer(1_000_000, 10_750_000)
    assert m == {"latency_ms": pytest.approx(0.75), "delay_margin_ms": 5.0}
    assert set(m) == set(DERIVED[LATENCY]["properties"])
    assert pairs.answer(1_000_000, 11_000_000) is None  # answered already
    assert pairs.answer(2_000_000, 11_000_000) is None  # never seen
    for k in range(5):
        pairs.sample(k, 100 + k)
    assert pairs.answer(0, 200) is None and pairs.answer(1, 200) is None  # beyond the newest 3
    assert pairs.answer(4, 204)["latency_ms"] == pytest.approx(100e-6)


def test_parameter_names_round_trip_and_other_forms_are_refused():
    assert parameter_name("/pd_flc", "k1") == "/pd_flc.k1"
    assert split_parameter_name("/pd_flc.k1") == ("/pd_flc", "k1")
    assert split_parameter_name("/ns/pd_flc.qos.depth") == ("/ns/pd_flc", "qos.depth")
    for bad in ("pd_flc.k1", "/pd_flc", "/.k1", "/pd_flc.", ""):
        with pytest.raises(ValueError, match="no parameter of the live view"):
            split_parameter_name(bad)


def test_a_value_takes_its_declared_type_and_a_bool_is_never_a_number():
    assert coerce("/n.k", 1, "double") == 1.0 and isinstance(coerce("/n.k", 1, "double"), float)
    assert coerce("/n.k", 0.5, "double") == 0.5
    assert coerce("/n.i", 3, "integer") == 3
    assert coerce("/n.b", True, "bool") is True
    assert coerce("/n.s", "all", "string") == "all"
    for value, kind in ((True, "double"), ("1.0", "double"), (1.5, "integer"), (False, "integer"), (1, "bool"),
                        (None, "string")):
        with pytest.raises(ValueError, match=f"/n.x = .*takes a {kind}"):
            coerce("/n.x", value, kind)


def test_the_address_is_an_ip_literal_and_loopback_is_told_apart():
    assert check_host("127.0.0.1") == "127.0.0.1"
    assert check_host("::1") == "::1"
    assert is_loopback("127.0.0.1") and is_loopback("::1")
    assert not is_loopback("0.0.0.0") and not is_loopback("192.168.1.5")
    for bad in ("localhost", "", "300.1.1.1", "127.0.0.1:8765"):
        with pytest.raises(ValueError, match="is not an IP address"):
            check_host(bad)


def test_the_config_ranges_refuse_what_no_server_can_use():
    assert LiveConfig().port == 8765
    for field, value in (("port", 70000), ("port", -1), ("niceness", 20), ("backlog", 0), ("delay_margin_ms", -1.0)):
        with pytest.raises(ValueError, match=field):
            LiveConfig(**{field: value})
