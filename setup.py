"""Package layout only (metadata lives in pyproject.toml).

plugins/, robots/ and trees/ sit at the top of the repository (the design card fixes that) but install under the
afi_bt namespace: a user's site-packages gets `afi_bt.plugins`, never a top-level `plugins` or `robots`.
"""

from setuptools import find_packages, setup

FOLDERS = {
    "afi_bt": "afi_bt",
    "afi_bt.plugins": "plugins",
    "afi_bt.robots": "robots",
    "afi_bt.trees": "trees",
}

packages: list[str] = []
for package, folder in FOLDERS.items():
    packages.append(package)
    packages += [f"{package}.{sub}" for sub in find_packages(where=folder)]

setup(packages=packages, package_dir=FOLDERS)
