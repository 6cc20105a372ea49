"""gcs.stack: running a system: gcs up/down, the secured mode's certificates, the zenoh side (supervisor, truth)."""
