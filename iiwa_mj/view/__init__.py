"""What a run looks like: metrics, the off-screen renderer, GIFs, plots and media."""
