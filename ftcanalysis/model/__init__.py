"""The quadcopter model: state layout, numeric dynamics, symbolic derivation (layer L1)."""
