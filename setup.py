import runpy
from glob import glob

from setuptools import setup

PACKAGE = "fjm_control"
EXECUTABLES = runpy.run_path(f"{PACKAGE}/core/graph.py")["EXECUTABLES"]
"""The node executables, from the one node table."""

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=[PACKAGE, *(f"{PACKAGE}.{layer}" for layer in ("core", "offline", "io", "ros", "nodes", "deploy", "tools", "bench")),
              "fjm_plant_sim", "fjm_plant_sim.nodes"],
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/config", glob("config/*.yaml") + glob("config/*.xml") + glob("config/*.json")),
        (f"share/{PACKAGE}/launch", glob("launch/*.launch.py")),
    ],
    install_requires=["setuptools"],
    python_requires=">=3.11",
    zip_safe=True,
    maintainer="fjm developers",
    maintainer_email="fjm-dev@example.org",
    description="Fuzzy and input-shaping vibration control of a flexible joint manipulator (ROS 2).",
    license="Apache-2.0",
    entry_points={
        "console_scripts": ["fjm = fjm_control.tools.cli:main",
                            *(f"{name} = fjm_control.ros.entry:{name}" for name in EXECUTABLES)],
    },
)
