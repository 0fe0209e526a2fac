"""Built-in robot models shipped as TOML files (see robot.model.load_robot)."""
