"""The vehicle terminal: sensor readers, rod placement, insertion detection, outbox."""
