"""Pure cores of oddchain_nodes (no ROS import): scenarios, local runs, analysis."""
