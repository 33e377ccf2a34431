"""Files: run records (journal, Parquet, metadata; the only module that knows the formats of what
nanopos writes), readers of measured data files, and the PNG plots."""
