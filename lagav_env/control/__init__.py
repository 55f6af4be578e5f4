"""The controller of the paper as pure functions, each citing its equation."""
