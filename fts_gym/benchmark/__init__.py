"""The benchmark's products: baseline reports and tables, the paper's figures, the expert tuner, ``fts-gym bench``."""
