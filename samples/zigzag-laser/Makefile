# Run this job: `make` (uses robohm from PATH, or ROBOHM=path/to/robohm). Then the same placed path
# as a controller-neutral motion list (the second writer of the post interface), verified the same way.
ROBOHM ?= robohm

.PHONY: all clean
all:
	$(ROBOHM) run .
	$(ROBOHM) post out/toolpath_robot.npz -o motion-list --controller csv --tool laser --job zigzag-laser

clean:
	rm -rf out .robohm-cache motion-list
