"""Live: the platform following a running simulator's telemetry (``ytgen live``, docs/live.md)."""
