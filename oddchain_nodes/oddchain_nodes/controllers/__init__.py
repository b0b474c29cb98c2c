"""Worked examples of vertex controllers (``controller: oddchain_nodes.controllers.MODULE:NAME``).

How a controller is written, loaded and called: :mod:`sim_bridge.controller`.
"""
