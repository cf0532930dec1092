"""Studies of many runs: sweep specs and files, rows, the journal, the engines (local, Ray) and plots."""
