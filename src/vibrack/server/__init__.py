"""The monitoring server: ingest, storage, coverage engine, dashboard and reports."""
