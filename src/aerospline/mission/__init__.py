"""aerospline.mission."""
