"""gfpas: gradient-free policy architecture search and safe policy adaptation."""

__version__ = "0.1.0"
