"""Motion captures and their file formats: records, C3D, OpenSim files, the replay timeline."""
