"""Names robohm's files and command line offer as choices, in pure Python (the argument parser lists
them before any numerical library loads): the accuracy metrics and the length units of input files."""

#: The accuracy value's forms (robot.evaluate): "physical" (joint errors weighted by their effect at the
#: TCP) and "paper" (Paper I eq 37's rank weights over the layers' work moves).
METRICS = ("physical", "paper")
#: Length units a model or measurement file may be in, and their size in mm.
UNITS = {"mm": 1.0, "m": 1000.0, "inch": 25.4}
