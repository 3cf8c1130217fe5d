"""Device interfaces, serial drivers and simulated devices (no Qt)."""
