"""Job runners behind one interface: in-process (SQLite) and the PostgreSQL queue."""
