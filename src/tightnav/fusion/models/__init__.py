"""Measurement models of the filter (:mod:`.base`: the protocol; one module per model)."""
