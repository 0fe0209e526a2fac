# Run this job: `make` (uses robohm from PATH, or ROBOHM=path/to/robohm). Plans the wall, then runs
# the simulated build loop (loop.py): a layer laid, its top scanned, `robohm adapt` re-plans the
# rest into out/adapt-K/, ten times; loop/report.html compares the top with and without the loop.
ROBOHM ?= robohm
PYTHON ?= $(if $(findstring /,$(ROBOHM)),$(dir $(ROBOHM))python,python3)

.PHONY: all clean
all:
	$(ROBOHM) run .
	$(PYTHON) loop.py $(ROBOHM)

clean:
	rm -rf out .robohm-cache scans loop
