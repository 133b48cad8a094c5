"""Validation scenarios of the paper (§2.4) and their report and plots."""
