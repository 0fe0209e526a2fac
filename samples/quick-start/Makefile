# Start a job from nothing: `robohm init` writes a commented job.toml with every key at its
# default (a text to deposit here), then one run with keys overridden on the command line
# (`--set`, checked as job.toml is, cached under its own key). Open job/out/report.html and
# job/out/viewer.html afterwards.
ROBOHM ?= robohm

.PHONY: all clean
all:
	$(ROBOHM) init job --text "robohm" --force
	$(ROBOHM) run job/job.toml --set job.name=quick-start --set model.height_mm=60 --set process.track_width_mm=3 --set outputs.csv=true

clean:
	rm -rf job
