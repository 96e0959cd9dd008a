"""Evaluation: test sets, predictions of every method, metric tables and figures (section 5)."""
