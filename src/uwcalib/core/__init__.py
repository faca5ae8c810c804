"""The bottom layer: errors, geometry, observations, targets and their parsing, file-system
helpers, the version. Imports nothing else of uwcalib (see docs/architecture.md)."""
