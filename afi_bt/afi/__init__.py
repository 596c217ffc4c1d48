"""AFI numerics: memory-trap detection, rollback choice, waypoint sampling, candidate scoring (arrays in, arrays out)."""
