"""Map the top-level folders onto the one import namespace ``isoplan`` (see docs/design)."""

from setuptools import find_packages, setup

ROOTS = {"spec": "isoplan.spec", "runner": "isoplan.runner", "backends": "isoplan.backends"}

packages = ["isoplan"]
for folder, name in ROOTS.items():
    packages += [name] + [f"{name}.{sub}" for sub in find_packages(folder)]

setup(packages=packages, package_dir={"isoplan": "isoplan", **{n: f for f, n in ROOTS.items()}})
