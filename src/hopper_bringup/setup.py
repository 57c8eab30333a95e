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
            "bringup = hopper_bringup.bringup:main",
            "composed = hopper_bringup.composed:main",
            "record = hopper_bringup.record:main",
            "analyze_bag = hopper_bringup.analyze_bag:main",
            "drop_test = hopper_bringup.drop_test:main",
            "identify = hopper_bringup.identify:main",
            "live_view = hopper_bringup.live_view:main",
        ],
    },
)
