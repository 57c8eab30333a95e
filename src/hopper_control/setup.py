from glob import glob

from setuptools import find_packages, setup

package_name = "hopper_control"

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
    description="Phase estimator, playback/PD controller and Poincare monitor of the hopper",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "estimator_node = hopper_control.entry:estimator_node",
            "controller_node = hopper_control.entry:controller_node",
            "monitor_node = hopper_control.entry:monitor_node",
        ],
    },
)
