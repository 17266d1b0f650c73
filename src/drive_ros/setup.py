from setuptools import find_packages, setup

package_name = "drive_ros"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    package_data={"drive_ros": ["fastdds_profile.xml"]},
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="Drive rig developers",
    maintainer_email="rig@example.org",
    description="The thin ROS shell shared by the rig's nodes",
    license="Apache-2.0",
    entry_points={"console_scripts": []},
)
