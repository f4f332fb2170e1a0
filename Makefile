# Shortcuts for dev.py, which needs nothing but Python and pip:
#   make demo  = python3 dev.py demo      make test  = python3 dev.py test
PYTHON ?= python3

.PHONY: demo test bench clean
demo:
	$(PYTHON) dev.py demo

test:
	$(PYTHON) dev.py test

bench: test
	.venv/bin/python benchmarks/bench_voxelize.py
	.venv/bin/python benchmarks/bench_thin.py
	.venv/bin/python benchmarks/bench_fit.py

clean:
	rm -rf out .pytest_cache
