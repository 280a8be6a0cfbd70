"""Packaging glue: maps the top-level cli/, urdf/ and worlds/ folders into the
installed `testbed` package (testbed.cli, testbed.urdf, testbed.worlds), so the wheel
carries them and nothing is looked up relative to the current directory."""
from setuptools import find_packages, setup

MAPPED = {"testbed.cli": "cli", "testbed.urdf": "urdf", "testbed.worlds": "worlds"}

setup(
    packages=find_packages(include=["testbed", "testbed.*"]) + list(MAPPED),
    package_dir=MAPPED,
    package_data={
        "testbed": ["data/*", "data/**/*", "experiments/presets/*.yaml"],
        "testbed.urdf": ["*.urdf"],
        "testbed.worlds": ["*.yaml"],
    },
)
