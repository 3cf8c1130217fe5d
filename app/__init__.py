"""The PySide6 application window (the only place Qt is imported)."""
