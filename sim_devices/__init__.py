"""Simulated twins of every device of the cell; they meet the gateway only on the wire."""
