"""Inverse dynamics of the full system and of the equivalent prosthesis subsystem (paper Sec. III), the
constrained dynamics the controllers use, and the paper's identities as numerical checks."""
