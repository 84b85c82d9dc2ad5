"""Evaluation harnesses that regenerate the paper's tables on our simulator."""
