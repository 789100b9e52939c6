"""A symbolic ALFRED household simulator with ALFWorld-style text observations."""
