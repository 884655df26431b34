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
            "plant_sim = fjm_control.entry:plant_sim",
            "fjm_driver = fjm_control.entry:fjm_driver",
            "reference = fjm_control.entry:reference",
            "zvdd_shaper = fjm_control.entry:zvdd_shaper",
            "pd_flc = fjm_control.entry:pd_flc",
            "nc_flc = fjm_control.entry:nc_flc",
            "mixer = fjm_control.entry:mixer",
            "recorder = fjm_control.entry:recorder",
            "composed = fjm_control.entry:composed",
        ],
    },
)
