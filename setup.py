"""The package list: everything under graphkit/ and cells/, plus the shipped graph files of
the checkout's top-level graphs/ folder installed as the package cells.graphs (so
`graphkit run tabletop` finds them in any install). The rest is in pyproject.toml."""

from setuptools import find_packages, setup

setup(packages=find_packages(include=["graphkit*", "cells*"]) + ["cells.graphs"],
      package_dir={"cells.graphs": "graphs"})
