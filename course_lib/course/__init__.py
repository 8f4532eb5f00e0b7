"""Course tooling: graded checks, grading, releasing student notebooks, benchmarks."""
