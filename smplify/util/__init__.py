"""Small helpers below every other layer (no torch, no smplify imports): atomic file writes,
image reading. Anything here may be imported from any layer."""
