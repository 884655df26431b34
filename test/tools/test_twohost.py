"""``fjm link-profile`` and the two-host helpers (no ROS, no namespaces)."""

from __future__ import annotations

import pathlib
import xml.etree.ElementTree as ET

import pytest

from fjm_control.bench.namespaces import TwoHosts
from fjm_control.tools.twohost import link_env, link_profile, main

NS = {"d": "http://www.eprosima.com"}


def _norm(e: ET.Element) -> list[tuple[str, str]]:
    return [(x.tag, (x.text or "").strip()) for x in e.iter()]


def test_a_host_profile_binds_udp_to_its_address_and_discovers_itself_and_the_peer():
    root = ET.fromstring(link_profile("192.168.10.1", "192.168.10.2"))
    prof = root.find("d:profiles", NS)
    desc = prof.find("d:transport_descriptors/d:transport_descriptor", NS)
    assert desc.find("d:type", NS).text == "UDPv4"
    part = prof.find("d:participant", NS)
    assert part.get("is_default_profile") == "true"
    rtps = part.find("d:rtps", NS)
    assert rtps.find("d:useBuiltinTransports", NS).text == "false"
    for where in ("d:defaultUnicastLocatorList", "d:builtin/d:metatrafficUnicastLocatorList"):
        assert [a.text for a in rtps.findall(f"{where}/d:locator/d:udpv4/d:address", NS)] == ["192.168.10.1"]
    peers = [a.text for a in rtps.findall("d:builtin/d:initialPeersList/d:locator/d:udpv4/d:address", NS)]
    assert peers == ["192.168.10.1", "192.168.10.2"]
    assert rtps.find("d:builtin/d:metatrafficMulticastLocatorList", NS) is None


def test_a_host_profile_has_the_timing_of_fjms_profile():
    from fjm_control.deploy.environment import PROFILE
    from fjm_control.deploy.files import config_file

    base = ET.parse(config_file(PROFILE, ".xml")).getroot().find("d:profiles", NS)
    link = ET.fromstring(link_profile("10.0.0.1", "10.0.0.2")).find("d:profiles", NS)
    for path in ("d:participant/d:rtps/d:builtin/d:discovery_config", "d:data_writer"):
        assert _norm(link.find(path, NS)) == _norm(base.find(path, NS))


@pytest.mark.parametrize("address,peer,words", [
    ("rig", "10.0.0.2", "--address must be an IPv4 address"),
    ("10.0.0.1", "::1", "--peer must be an IPv4 address"),
    ("127.0.0.1", "10.0.0.2", "a host's address on the link"),
    ("10.0.0.1", "239.255.0.1", "a host's address on the link"),
    ("10.0.0.1", "10.0.0.1", "both 10.0.0.1"),
])
def test_bad_addresses_are_refused_with_the_reason(address, peer, words):
    with pytest.raises(ValueError, match=words):
        link_profile(address, peer)


def test_the_command_writes_a_new_file_only(tmp_path, capsys):
    out = tmp_path / "rig.xml"
    assert main(["--address", "10.0.0.1", "--peer", "10.0.0.2", "--out", str(out)]) == 0
    ET.parse(out)
    assert main(["--address", "10.0.0.1", "--peer", "10.0.0.2", "--out", str(out)]) == 2
    assert "exists" in capsys.readouterr().err
    assert main(["--address", "x", "--peer", "10.0.0.2"]) == 2
    assert "fjm link-profile: --address must be an IPv4 address" in capsys.readouterr().err


def test_the_hosts_mirror_each_other_and_fit_interface_names():
    h = TwoHosts("1234567")
    assert (h.rig.address, h.rig.peer) == (h.ctl.peer, h.ctl.address)
    assert h.rig.netns != h.ctl.netns and len(h.rig.interface) <= 15 and len(h.ctl.interface) <= 15
    assert h.rig.command(["plant_sim"]) == ["ip", "netns", "exec", h.rig.netns, "plant_sim"]
    assert link_env(pathlib.Path("/x.xml")) == {
        "FASTDDS_DEFAULT_PROFILES_FILE": "/x.xml", "ROS_AUTOMATIC_DISCOVERY_RANGE": "SYSTEM_DEFAULT"}
