"""Analysis layers: symbolic conditions (SymPy) and linear loops (python-control) (layer L6)."""
