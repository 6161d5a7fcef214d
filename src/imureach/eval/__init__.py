"""Evaluation: errors against ground truth, summaries over time and over the board, figures."""
