from setuptools import find_packages, setup

package_name = "drive_diagnosis"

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
    description="Model-discrepancy diagnosis: locate, name and fit the physics a model leaves out",
    license="Apache-2.0",
    entry_points={"console_scripts": []},
)
