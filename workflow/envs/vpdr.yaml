# Software environment of every rule (used with `--sdm conda`; `make setup` builds the same in .venv).
channels:
  - conda-forge
dependencies:
  - python=3.11
  - pip
  - pip:
      - -r ../../environment.lock
