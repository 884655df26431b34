"""``fjm link-profile``: the Fast DDS profile of one host of a two-host deployment (two such hosts
on one machine, for the tests and the bench, are :mod:`fjm_control.bench.namespaces`).

A host's profile announces and takes its traffic (discovery and data) on its link address alone,
UDPv4 only, discovers by unicast its own address and the peer's (no multicast, no shared memory),
and has the timing of ``config/fastdds.xml``. (An ``interfaceWhiteList`` of that address, the
obvious alternative, kept Fast DDS from ever matching across the two namespaces.)
Apply it with ``FASTDDS_DEFAULT_PROFILES_FILE=<file>`` and
``ROS_AUTOMATIC_DISCOVERY_RANGE=SYSTEM_DEFAULT`` (docs/deployment.md).
"""

from __future__ import annotations

import argparse
import ipaddress
import pathlib
import sys
import xml.etree.ElementTree as ET

RIG_ADDRESS = "198.18.0.1"
CTL_ADDRESS = "198.18.0.2"
PREFIX_LEN = 30
"""The namespaces' link: 198.18.0.0/15 is reserved for benchmarking (RFC 2544), so these
addresses belong to no real network."""
MAX_PARTICIPANTS = 32
"""Participants per host that unicast discovery reaches (Fast DDS ``maxInitialPeersRange``)."""

_NS = "http://www.eprosima.com"


def check_address(text: str, what: str) -> str:
    """``text`` as a plain IPv4 address; ValueError naming ``what`` otherwise."""
    try:
        address = ipaddress.IPv4Address(text)
    except ValueError:
        raise ValueError(f"{what} must be an IPv4 address like 192.168.10.2, got {text!r}") from None
    if address.is_multicast or address.is_unspecified or address.is_loopback:
        raise ValueError(f"{what} must be a host's address on the link, got {text}")
    return str(address)


def _timing() -> tuple[ET.Element, ET.Element]:
    """The discovery and heartbeat elements of ``config/fastdds.xml``."""
    from fjm_control.deploy.environment import PROFILE
    from fjm_control.deploy.files import config_file

    profiles = ET.parse(config_file(PROFILE, ".xml")).getroot().find(f"{{{_NS}}}profiles")
    discovery = profiles.find(f"{{{_NS}}}participant/{{{_NS}}}rtps/{{{_NS}}}builtin/{{{_NS}}}discovery_config")
    writer = profiles.find(f"{{{_NS}}}data_writer")
    return discovery, writer


def link_profile(address: str, peer: str) -> str:
    """The profile (XML text) of the host at ``address`` whose one peer is ``peer``."""
    address = check_address(address, "--address")
    peer = check_address(peer, "--peer")
    if address == peer:
        raise ValueError(f"--address and --peer are both {address}: give this host's and the other's")
    ET.register_namespace("", _NS)

    def el(parent: ET.Element, tag: str, text: str | None = None) -> ET.Element:
        e = ET.SubElement(parent, f"{{{_NS}}}{tag}")
        if text is not None:
            e.text = text
        return e

    def locator(parent: ET.Element, ip: str) -> None:
        el(el(el(parent, "locator"), "udpv4"), "address", ip)

    root = ET.Element(f"{{{_NS}}}dds")
    profiles = el(root, "profiles")
    desc = el(el(profiles, "transport_descriptors"), "transport_descriptor")
    el(desc, "transport_id", "fjm_link")
    el(desc, "type", "UDPv4")
    el(desc, "maxInitialPeersRange", str(MAX_PARTICIPANTS))
    part = el(profiles, "participant")
    part.set("profile_name", "fjm_link")
    part.set("is_default_profile", "true")
    rtps = el(part, "rtps")
    el(rtps, "useBuiltinTransports", "false")
    el(el(rtps, "userTransports"), "transport_id", "fjm_link")
    locator(el(rtps, "defaultUnicastLocatorList"), address)
    builtin = el(rtps, "builtin")
    locator(el(builtin, "metatrafficUnicastLocatorList"), address)
    peers = el(builtin, "initialPeersList")
    locator(peers, address)
    locator(peers, peer)
    discovery, writer = _timing()
    builtin.append(discovery)
    profiles.append(writer)
    ET.indent(root)
    head = (f"<!-- fjm link profile of the host at {address}, peer {peer} (fjm link-profile; "
            f"docs/deployment.md): UDPv4 locators on {address} alone, unicast discovery of this host and the "
            f"peer, no shared memory, no multicast; timing of config/fastdds.xml. Apply with "
            f"FASTDDS_DEFAULT_PROFILES_FILE=<this file> ROS_AUTOMATIC_DISCOVERY_RANGE=SYSTEM_DEFAULT. -->")
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + head + "\n" + ET.tostring(root, encoding="unicode") + "\n"


def link_env(profile: pathlib.Path) -> dict[str, str]:
    """The environment variables that put a node on a host's link profile."""
    return {"FASTDDS_DEFAULT_PROFILES_FILE": str(profile), "ROS_AUTOMATIC_DISCOVERY_RANGE": "SYSTEM_DEFAULT"}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="fjm link-profile", description=__doc__.split("\n\n")[0])
    ap.add_argument("--address", required=True, help="this host's IPv4 address on the link to the other")
    ap.add_argument("--peer", required=True, help="the other host's IPv4 address on that link")
    ap.add_argument("--out", type=pathlib.Path, default=None, help="write the profile here (default: stdout)")
    a = ap.parse_args(argv)
    try:
        text = link_profile(a.address, a.peer)
    except ValueError as exc:
        print(f"fjm link-profile: {exc}", file=sys.stderr)
        return 2
    if a.out is None:
        sys.stdout.write(text)
        return 0
    if a.out.exists():
        print(f"fjm link-profile: {a.out} exists; remove it or choose another --out", file=sys.stderr)
        return 2
    a.out.write_text(text)
    print(f"wrote {a.out}; apply it with FASTDDS_DEFAULT_PROFILES_FILE={a.out.resolve()} "
          f"ROS_AUTOMATIC_DISCOVERY_RANGE=SYSTEM_DEFAULT")
    return 0
