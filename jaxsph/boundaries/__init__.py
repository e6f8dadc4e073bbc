"""Contact between unbonded particles and rigid walls."""
