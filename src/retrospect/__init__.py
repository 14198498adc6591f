"""retrospect: closed-loop trajectory prediction that learns from its own past errors."""

__version__ = "0.1.0"
