"""The tasks a worker process runs, below the pool, which knows them by name (:mod:`.registry`)."""
