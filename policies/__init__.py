"""Learned critics, the ClutterNav planner and baselines; builds on `twin`."""
