"""What a run looks like: metrics, cameras, the GL backend, the renderer, GIFs, plots and media."""
