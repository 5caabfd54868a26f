"""Layer 8: file I/O, reports and plots."""
