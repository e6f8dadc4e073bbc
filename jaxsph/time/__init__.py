"""Time stepping: the pure step, the chunked scan and the Python driver."""
