"""One module per ``smsl-dataset`` verb."""
