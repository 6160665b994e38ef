"""Inputs of a run: reference trajectories (with derivatives up to the third) and external forces."""
