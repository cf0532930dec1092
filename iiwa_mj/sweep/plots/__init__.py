"""A sweep's figures and summary table, drawn from its results.csv."""
