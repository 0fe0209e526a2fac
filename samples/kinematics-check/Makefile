# Kinematics check of the NACHI SC300F-02: the paper's base configuration (Paper I §5,
# [-90, 70, -20, 0, -50, 90] with its minus signs restored) through fk, then every IK branch
# of the resulting pose, then a pose out of reach (which must fail with exit code 3), then the
# joint stiffnesses identified from (synthetic) loaded-displacement measurements.
ROBOHM ?= robohm

.PHONY: all clean
all:
	$(ROBOHM) fk --robot nachi_sc300f02 --joints -90 70 -20 0 -50 90
	$(ROBOHM) ik --robot nachi_sc300f02 --pose 0 -1600 1000 0 0 180
	@$(ROBOHM) ik --pose 9000 0 0 0 0 0 2>&1; test $$? -eq 3 && echo "out-of-reach pose rejected as expected"
	$(ROBOHM) identify-stiffness stiffness-measurements.csv --target 120 60 300 -o stiffness

clean:
	rm -rf stiffness
