"""The file formats of FORMATS.md: readers, writers and the helpers they share."""
