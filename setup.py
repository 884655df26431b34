from glob import glob

from setuptools import setup

PACKAGE = "fjm_control"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=[PACKAGE, f"{PACKAGE}.nodes", "fjm_plant_sim"],
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/config", glob("config/*.yaml")),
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
        "console_scripts": [
            "fjm = fjm_control.cli:main",
            "plant_sim = fjm_plant_sim.plant_sim:main",
            "fjm_driver = fjm_plant_sim.driver:main",
            "reference = fjm_control.nodes.reference:main",
            "zvdd_shaper = fjm_control.nodes.zvdd_shaper:main",
            "pd_flc = fjm_control.nodes.pd_flc:main",
            "nc_flc = fjm_control.nodes.nc_flc:main",
            "mixer = fjm_control.nodes.mixer:main",
            "recorder = fjm_control.nodes.recorder:main",
            "composed = fjm_control.nodes.composed:main",
        ],
    },
)
