"""The robot's surroundings: the oxygen field and the navigation target (lowest layer, beside the
mechanics and the FMI layer)."""
