"""The real-robot side of the action interface, and emulators that serve the twin over the real protocols."""
