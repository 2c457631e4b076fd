"""The application layer: the CLI, the one-log pipeline, the fleet runner, sweep and diff — the only code that wires readers, the core and reports (DESIGN §1)."""
