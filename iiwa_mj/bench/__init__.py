"""The control tick's benchmark: its task, tick timer, run, records, report and tracking, the host, the mink peer."""
