from glob import glob

from setuptools import find_packages, setup

package_name = "hopper_hardware"

setup(
    name=package_name,
    version="0.2.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
        ("share/" + package_name + "/config", glob("config/*")),
    ],
    install_requires=["setuptools"],
    extras_require={"test": ["pytest"]},
    zip_safe=True,
    maintainer="Hopper suite developers",
    maintainer_email="hopper-suite@example.com",
    description="The hardware side of the robot interface",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "bridge_node = hopper_hardware.entry:bridge_node",
            "hardware_emulator = hopper_hardware.entry:hardware_emulator",
        ],
    },
)
