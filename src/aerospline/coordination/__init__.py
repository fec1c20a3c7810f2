"""aerospline.coordination."""
