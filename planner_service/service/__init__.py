"""The zenoh face of the planning core: the daemon, the worker pool, the shared map store, the
queryables, and the client library that speaks the same protocol from the other side."""
