"""`clutternav emulate` and `clutternav run`: the hardware bridge's commands (wiring only)."""
