"""Bring-up of the ASV-UAV stack: orchestrator, recorder, replay, evaluation and visualization."""
