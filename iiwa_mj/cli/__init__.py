"""The ``iiwa-mj`` command line: one module per command, and the options they share."""
