"""Measurement cycles: inspection plans, path generation, the orchestrator, calibration and inspection."""
