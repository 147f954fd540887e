"""Campaign configurations shipped with `twin` (``twin campaign --config <name>``)."""
