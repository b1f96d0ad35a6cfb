"""One module per `clutternav` sub-command: argument definitions and a thin `run`."""
