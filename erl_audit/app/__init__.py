"""The application layer: the only code that wires the core, readers and reports."""
