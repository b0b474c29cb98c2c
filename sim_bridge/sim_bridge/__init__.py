"""Physics of the emulated odd chain (pure numpy) and the bridge node around it."""
