"""The seed's experiments (section 7), runnable and reproducible."""
