"""Tests of kinestream.core.ride (a package, so its module names stay unique)."""
