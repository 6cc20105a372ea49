"""gcs.files: file formats: QGroundControl plans, parameter files, the mission TOML check."""
