# Two entry points for a fresh machine (see README):
#   make demo   set up .venv from environment.lock, generate the toy data, run the toy DAG
#   make test   set up .venv, then lint + the whole test suite (what CI runs)
VENV ?= .venv
PY := $(VENV)/bin/python
SNAKEMAKE := $(VENV)/bin/snakemake
JOBS ?= 2
TARGET ?= results/tables/posest.csv

.PHONY: setup system-deps demo test lint clean

setup: $(VENV)/.installed

$(VENV)/.installed: environment.lock pyproject.toml
	$(MAKE) system-deps
	python3 -m venv $(VENV)
	$(VENV)/bin/pip install -q -r environment.lock
	$(VENV)/bin/pip install -q --no-deps --no-build-isolation -e .
	$(PY) -c "import open3d, pycolmap, torch, zarr; print('vpdr environment ok: torch', torch.__version__)"
	touch $@

# open3d needs libusb-1.0-0 on a bare Debian machine; installed only when missing and we are root.
system-deps:
	@if ! ldconfig -p | grep -q libusb-1.0.so.0; then \
	  if [ "$$(id -u)" = 0 ]; then apt-get update -qq && apt-get install -y -qq libusb-1.0-0 libgomp1 libgl1; \
	  else echo "install libusb-1.0-0 (e.g. sudo apt-get install libusb-1.0-0), then rerun"; exit 1; fi; \
	fi

demo: setup
	$(SNAKEMAKE) -j$(JOBS) $(TARGET)

lint: setup
	$(VENV)/bin/ruff check .
	$(SNAKEMAKE) --lint
	$(SNAKEMAKE) -n $(TARGET) --quiet all

test: lint
	$(VENV)/bin/pytest -q

clean:
	rm -rf results logs resources .snakemake benchmarks/results
