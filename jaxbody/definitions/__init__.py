"""Shipped measurement definitions (data files) and the scripts that derive them."""
