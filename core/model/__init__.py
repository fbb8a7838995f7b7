"""Musculoskeletal models as Pinocchio models: OpenSim .osim files and CusToM tables."""
