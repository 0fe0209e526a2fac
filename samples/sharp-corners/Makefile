# Run this job: `make` (uses robohm from PATH, or ROBOHM=path/to/robohm).
ROBOHM ?= robohm

.PHONY: all clean
all:
	$(ROBOHM) run .

clean:
	rm -rf out .robohm-cache
