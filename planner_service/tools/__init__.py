"""Tools around the library: benchmarks, pictures, demo orchestration, process helpers.

They start robot-side programs (``clients``) only as processes, never by import."""
