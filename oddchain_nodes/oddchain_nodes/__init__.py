"""Vertex controller node, launcher, scenarios and the oddchain CLI."""
