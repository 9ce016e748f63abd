"""The model: subject and prosthesis definitions, the planar model spec and its joint tree, and the Pinocchio
models of the full system and its equivalent subsystem."""
