"""The pipeline: stages built from the config and run over a log."""
