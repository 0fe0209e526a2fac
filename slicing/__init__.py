"""Model loading, text models, layers, contour points and toolpaths."""
