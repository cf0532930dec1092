"""The control tick's benchmark, its report, and the mink peer."""
