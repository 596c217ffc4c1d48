"""AfiFlow: a small pi0-style flow-matching visuomotor policy (configuration, model, plugin, training)."""
