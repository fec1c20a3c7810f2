"""aerospline.spline."""
