from glob import glob

from setuptools import find_packages, setup

package_name = "hopper_bringup"

setup(
    name=package_name,
    version="0.2.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
        ("share/" + package_name + "/launch", glob("launch/*.launch.py")),
    ],
    install_requires=["setuptools"],
    extras_require={"test": ["pytest"]},
    zip_safe=True,
    maintainer="Hopper suite developers",
    maintainer_email="hopper-suite@example.com",
    description="Bringup of a whole hopper graph",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "bringup = hopper_bringup.entry:bringup",
            "composed = hopper_bringup.entry:composed",
            "record = hopper_bringup.entry:record",
            "analyze_bag = hopper_bringup.entry:analyze_bag",
            "drop_test = hopper_bringup.entry:drop_test",
            "identify = hopper_bringup.entry:identify",
            "live_view = hopper_bringup.entry:live_view",
            "replanner = hopper_bringup.entry:replanner",
        ],
    },
)
