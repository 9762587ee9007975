"""Appearance: colours of the fitted bodies from the images, computed after fitting.

Per-vertex colours and UV texture maps for the visible surface (visibility from a depth pass of
everybody), filled over the unseen surface; several frames combine by visibility and viewing
angle. Fits are never changed.
"""
