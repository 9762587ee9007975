"""Pose and shape priors trained from CMU motion capture, with their weight files."""
