"""Telemetry: one fixed-size record per cycle, a ring buffer, a recorder and plots."""
