from setuptools import find_packages, setup

package_name = "drive_truthsim"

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
    description="Independent truth drive simulator writing contract recordings with hidden effects",
    license="Apache-2.0",
    entry_points={"console_scripts": []},
)
