"""One module per ``smsl-train`` verb."""
