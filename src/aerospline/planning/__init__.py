"""aerospline.planning."""
