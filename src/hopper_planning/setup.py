from setuptools import find_packages, setup

package_name = "hopper_planning"

setup(
    name=package_name,
    version="0.2.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
    ],
    install_requires=["setuptools"],
    extras_require={"test": ["pytest"]},
    zip_safe=True,
    maintainer="Hopper suite developers",
    maintainer_email="hopper-suite@example.com",
    description="Offline motion planning and analysis of the hopper",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "optimize = hopper_planning.entry:optimize",
            "reproduce = hopper_planning.entry:reproduce",
            "playback = hopper_planning.entry:playback",
            "study = hopper_planning.entry:study",
        ],
    },
)
