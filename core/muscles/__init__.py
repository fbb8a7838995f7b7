"""Muscles: paths, Hill curves, EMG, recruitment by static optimisation, MusIC."""
