"""aerospline.viz."""
