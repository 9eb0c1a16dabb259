# ik_service: the two commands of the README, and helpers.
#   make run   set up (idempotent), then start the node on the bundled 2-link arm
#   make test  set up (idempotent), then run the whole test suite
.DEFAULT_GOAL := help
VENV := .venv
PYTHON := $(VENV)/bin/python
PARAMS := config/ik_service.yaml

.PHONY: help setup run test benchmark clean

help:
	@echo "make setup      create .venv, install the pinned requirements, build the interfaces"
	@echo "make run        setup, then start ik_node on the bundled 2-link arm"
	@echo "make test       setup, then run the whole test suite"
	@echo "make benchmark  setup, install the benchmark peers, run every benchmark/*.py"
	@echo "make clean      remove .venv and colcon's build/ install/ log/"

setup:
	@bash scripts/setup.sh

run: setup
	$(VENV)/bin/ik_node --ros-args --params-file $(PARAMS)

# pytest exits 5 when it collected no test: that is a failure here.
test: setup
	@$(PYTHON) -m pytest test; rc=$$?; \
	if [ $$rc -eq 5 ]; then echo "make test: pytest collected no tests" >&2; exit 1; fi; \
	exit $$rc

benchmark: setup
	$(VENV)/bin/pip install -q -r requirements-benchmark.txt
	@set -e; found=0; for script in benchmark/*.py; do \
	  [ -f "$$script" ] || continue; found=1; \
	  echo "== $$script"; $(PYTHON) "$$script"; \
	done; \
	if [ $$found -eq 0 ]; then echo "make benchmark: no benchmark/*.py script" >&2; exit 1; fi

clean:
	rm -rf $(VENV) build install log
