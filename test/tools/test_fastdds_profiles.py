"""fjm's Fast DDS profiles (config/fastdds*.xml): one timing in both, and Fast DDS accepts each."""

from __future__ import annotations

import subprocess
import sys
import xml.etree.ElementTree as ET

import pytest

from fjm_control.deploy.environment import PROFILE, UDP_PROFILE

from fjm_control.deploy.files import config_file

NS = {"d": "http://www.eprosima.com"}
TIMING = ("d:participant/d:rtps/d:builtin/d:discovery_config", "d:data_writer/d:times")


def _timing(name: str) -> list[str]:
    profiles = ET.parse(config_file(name, ".xml")).getroot().find("d:profiles", NS)
    found = [profiles.find(path, NS) for path in TIMING]
    assert all(f is not None for f in found), name
    return [" ".join(ET.tostring(f, encoding="unicode").split()) for f in found]


def test_both_profiles_carry_the_same_discovery_and_heartbeat_timing():
    assert _timing(PROFILE) == _timing(UDP_PROFILE)
    assert "leaseAnnouncement>" in _timing(PROFILE)[0] and "heartbeat_period>" in _timing(PROFILE)[1]


@pytest.mark.ros
@pytest.mark.parametrize("name,discovery", [(PROFILE, "LOCALHOST"), (UDP_PROFILE, "SYSTEM_DEFAULT")])
def test_fast_dds_parses_each_profile_without_an_error(name, discovery, tmp_path):
    """Fast DDS skips a profile it cannot parse and says so only on stderr ("XMLPARSER Error")."""
    from rosgraph import env_for, new_domain

    env = env_for(new_domain(), tmp_path)
    env.update(FASTDDS_DEFAULT_PROFILES_FILE=str(config_file(name, ".xml")), ROS_AUTOMATIC_DISCOVERY_RANGE=discovery)
    code = "import rclpy; rclpy.init(); rclpy.create_node('profile_check').destroy_node(); rclpy.shutdown(); print('ok')"
    p = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=60)
    assert p.returncode == 0 and p.stdout.strip() == "ok", p.stdout + p.stderr
    assert "XMLPARSER" not in p.stderr and "Error" not in p.stderr, p.stderr
