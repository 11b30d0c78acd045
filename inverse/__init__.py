"""inverse — damage identification from measured vehicle accelerations, built on vbijax."""
