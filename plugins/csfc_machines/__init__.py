"""csfc built-in machine models: kinematic chains described by TOML files."""
