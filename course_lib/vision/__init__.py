"""Image processing: dark-blob centroids (WH) and colour segmentation (LR)."""
