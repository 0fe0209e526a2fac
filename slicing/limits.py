"""The slicer's size limits: the defaults of job.toml [limits] (checked before the work starts)."""

#: Default limit on the layers of one slicing (job.toml [limits] max_layers).
MAX_LAYERS = 20_000
#: Default limit on the points of one zigzag path (job.toml [limits] max_path_points).
MAX_PATH_POINTS = 5_000_000
