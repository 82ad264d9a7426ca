"""Package discovery that cannot drift from the source tree.

``bodyschema/`` and its subpackages are found by setuptools' ``find_packages``, the launcher plugin
``hydra_plugins/bodyschema_launcher`` is named (``hydra_plugins`` is a namespace shared with Hydra's
other plugins, without an ``__init__``); the Hydra config
tree ``conf/`` ships as the package ``bodyschema.conf`` (so that ``pkg://bodyschema.conf`` resolves
from an installed wheel), and every folder below it becomes a subpackage carrying its YAML files.
Everything else lives in ``pyproject.toml``.
"""

from pathlib import Path

from setuptools import find_namespace_packages, find_packages, setup

here = Path(__file__).parent
conf_packages = ["bodyschema.conf"] + [f"bodyschema.conf.{p}" for p in find_namespace_packages(str(here / "conf"), exclude=["*__pycache__*"])]

setup(
    # hydra_plugins is Hydra's namespace for launchers: bodyschema's (hydra/launcher=local) lives there
    packages=find_packages(include=["bodyschema", "bodyschema.*"]) + conf_packages + ["hydra_plugins.bodyschema_launcher"],
    package_dir={"bodyschema": "bodyschema", "bodyschema.conf": "conf"},
    package_data={"bodyschema": ["data/*.yaml"]} | {package: ["*.yaml"] for package in conf_packages},
)
