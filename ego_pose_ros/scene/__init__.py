"""Objects (chair, table, box, obstacles), scene assembly and head-camera rendering."""
