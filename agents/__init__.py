"""The actor runtime, the agents and the CLI of boxpush."""
