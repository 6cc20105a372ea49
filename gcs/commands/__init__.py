"""gcs.commands: the gcs subcommands, one module per command family."""
