"""ReflectScan: reflectance estimation for laser-scanned objects (command line)."""

__version__ = "0.1.0"
