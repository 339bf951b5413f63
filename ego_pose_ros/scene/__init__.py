"""Objects (chair, box, obstacles), scene assembly and the interpenetration check."""
