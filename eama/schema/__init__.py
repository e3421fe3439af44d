"""The typed run configuration behind conf/ (the YAML defaults) and the mapping of older spellings."""
