"""Launch scripts: start graphs of kinestream nodes."""
