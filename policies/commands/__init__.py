"""`clutternav` sub-commands that need torch (training, scoring, evaluation, demo)."""
