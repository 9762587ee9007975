"""Small helpers below every other layer (no torch at import; only :mod:`smplify.errors` from
smplify): atomic file writes, image reading. Any layer may import them."""
