from setuptools import find_packages, setup

package_name = "drive_control"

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
    description="Drive controllers: cascaded PI, PID speed loop, vector control",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "dc_controller = drive_control.dc_controller_node:main",
            "irfoc_controller = drive_control.irfoc_node:main",
            "pmsm_foc_controller = drive_control.pmsm_foc_node:main",
            "robust_motion_controller = drive_control.robust_motion_node:main",
            "im_identification = drive_control.identification_node:main",
        ],
    },
)
