"""The Drake model and reference of a mechanism, and both formulations behind one type."""
