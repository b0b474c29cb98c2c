# The two set-up commands of the README: `make demo` and `make test`. Both bootstrap first.
PYTHON ?= python3
export PYTHON

.PHONY: bootstrap demo test test-unit test-long clean

bootstrap:
	@$(PYTHON) tools/bootstrap.py

demo: bootstrap
	@./oddchain run truss --transport dds --clock lockstep --duration 20

test: bootstrap
	@tools/in-env python -m pytest -q tests -m "not long"

# The checks of many minutes that make test leaves out (the full report: ~2-6 min on 2 cores).
test-long: bootstrap
	@tools/in-env python -m pytest -q tests -m long

test-unit: bootstrap
	@tools/in-env python -m pytest -q tests -m "not integration and not long"

clean:
	rm -rf ros_ws/build ros_ws/install ros_ws/log .stamps
