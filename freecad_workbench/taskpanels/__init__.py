"""Task panels of the CitySeam objects (GUI only)."""
