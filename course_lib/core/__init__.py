"""Shared machinery of both papers: networks, rotations, recursive motion, NFQ, seeds, files."""
