"""Insulin pump: applies the controller's buffered schedule, falls back to basal."""
