"""Stereo vision, point clouds, surfaces and path compensation."""
