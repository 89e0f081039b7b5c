"""Vectorised dynamic-window local controller with Nav2-style critics, current-aware rollouts, segment manager and progress checking."""
