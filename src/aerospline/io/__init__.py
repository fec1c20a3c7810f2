"""aerospline.io."""
