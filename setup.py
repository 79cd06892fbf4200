"""The packages of the distribution (the rest of the metadata is in pyproject.toml).

Besides the ``adaptformer*`` and ``plugins*`` packages, the top-level ``configs/`` folder (planner
presets, benchmark.yaml, row configs and their overlays) ships as package data, mapped to
``adaptformer/_configs/`` in a wheel: adaptformer/configs.py finds it there, or ``configs/`` itself in a
checkout or an editable install. pyproject.toml cannot map a folder outside the packages, hence this file.
"""

from setuptools import find_namespace_packages, setup

CONFIGS = "adaptformer._configs"
config_packages = [CONFIGS, *(f"{CONFIGS}.{name}" for name in find_namespace_packages(where="configs"))]

setup(
    packages=[*find_namespace_packages(include=["adaptformer*", "plugins*"]), *config_packages],
    package_dir={CONFIGS: "configs"},
    package_data={name: ["*.yaml"] for name in config_packages},
)
