"""aerospline.sim."""
