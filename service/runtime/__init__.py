"""The worker pool and what it needs: process slots, admission, byte-bounded caches, heap trimming."""
