from setuptools import find_packages, setup

package_name = "drive_rig"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="Drive rig developers",
    maintainer_email="rig@example.org",
    description="Experiments, recording, replay, benchmarks and the rig command line",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "scenario = drive_rig.scenario_node:main",
            "recorder = drive_rig.recorder_node:main",
            "replay = drive_rig.replay_node:main",
            "container = drive_rig.container:main",
            "rig = drive_rig.cli:main"
        ],
    },
)
