# Software of every workflow rule, for `snakemake --sdm conda` (otherwise the rules
# use the active environment, where `pip install -e .` put `icelattice` on PATH).
# The dependencies are those of pyproject.toml; icelattice itself is pip-installed
# from this repository. Conda runs pip in the folder Snakemake copies this file to,
# <working directory>/.snakemake/conda/, so "../.." is the repository when the
# working directory is the repository root (the default; with --directory elsewhere,
# install icelattice into the environment yourself or use the active environment).
channels:
  - conda-forge
  - nodefaults
dependencies:
  - python >=3.10
  - numpy >=1.24
  - scipy >=1.10
  - numba >=0.58
  - pandas >=2.0
  - pyarrow >=14
  - seaborn >=0.13
  - matplotlib >=3.7
  - jsonschema >=4.0
  - pyyaml >=6.0
  - salib >=1.4
  - scikit-learn >=1.3
  - pip
  - pip:
      - "-e ../.."
