# Run this job: `make` (uses robohm from PATH, or ROBOHM=path/to/robohm). The inputs (STEP part,
# stereo images, calibration, marker layout) are made by make_inputs.py when missing.
ROBOHM ?= robohm
PYTHON ?= $(if $(findstring /,$(ROBOHM)),$(dir $(ROBOHM))python,python3)
INPUTS := bearing_seat.step left.png right.png stereo.json markers.csv

.PHONY: all clean inputs
all: $(INPUTS)
	$(ROBOHM) run .

$(INPUTS): | make_inputs.py  # made when missing (the committed ones are what it makes)
	$(PYTHON) make_inputs.py

inputs:
	$(PYTHON) make_inputs.py

clean:
	rm -rf out .robohm-cache
