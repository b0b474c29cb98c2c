# The two set-up commands of the README: `make demo` and `make test`. Both bootstrap first.
PYTHON ?= python3
export PYTHON

.PHONY: bootstrap demo test test-unit clean

bootstrap:
	@$(PYTHON) tools/bootstrap.py

demo: bootstrap
	@./oddchain run truss --transport dds --clock lockstep --duration 20

test: bootstrap
	@tools/in-env python -m pytest -q tests

test-unit: bootstrap
	@tools/in-env python -m pytest -q tests -m "not integration"

clean:
	rm -rf ros_ws/build ros_ws/install ros_ws/log .stamps
