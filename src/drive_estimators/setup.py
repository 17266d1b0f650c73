from setuptools import find_packages, setup

package_name = "drive_estimators"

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
    description="Parameter and state estimators: load-torque observer and more",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "load_torque_observer = drive_estimators.load_torque_observer_node:main",
            "pmsm_flux_estimator = drive_estimators.pmsm_flux_estimator_node:main",
            "im_observer = drive_estimators.im_observer_node:main",
            "instantaneous_speed_observer = drive_estimators.instantaneous_speed_observer_node:main",
            "brushless_identifier = drive_estimators.brushless_identifier_node:main",
            "brushless_sensorless = drive_estimators.brushless_sensorless_node:main",
        ],
    },
)
