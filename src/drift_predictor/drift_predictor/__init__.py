"""Floater tracking (Kalman filter, global assignment), flow-field estimation and drift prediction with a query API for the planner."""
